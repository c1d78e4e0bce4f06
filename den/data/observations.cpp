#include <den/data/observations.h>

#include <den/util/checks.h>

namespace den {

void validate(const Observations& obs, const std::string& source) {
  const std::string s = source + ": ";
  TORCH_CHECK(obs.I.defined() && obs.I.dim() == 3 && (obs.I.size(2) == 1 || obs.I.size(2) == 3), s, "I has shape ",
              shape_string(obs.I), "; expected [n_p, m, C] with C = 1 or 3");
  const int64_t n_p = obs.I.size(0), m = obs.I.size(1);
  check_finite(obs.I, (s + "I").c_str());
  check_finite(obs.P, (s + "P").c_str());
  check_finite(obs.L, (s + "L").c_str());
  check_same_dtype(obs.I, (s + "I").c_str(), obs.P, "P");
  check_same_dtype(obs.I, (s + "I").c_str(), obs.L, "L");
  TORCH_CHECK(obs.P.dim() == 3 && obs.P.size(0) == n_p && obs.P.size(1) == m &&
                  (obs.P.size(2) == 4 || obs.P.size(2) == 1),
              s, "P has shape ", shape_string(obs.P), "; expected [", n_p, ", ", m, ", 4] or [", n_p, ", ", m, ", 1]");
  TORCH_CHECK(obs.L.dim() <= 3, s, "L has shape ", shape_string(obs.L), "; expected broadcastable to ",
              shape_string(obs.I));
  try {
    (void)obs.L.expand_as(obs.I);
  } catch (const c10::Error&) {
    TORCH_CHECK(false, s, "L has shape ", shape_string(obs.L), "; expected broadcastable to ", shape_string(obs.I));
  }
  TORCH_CHECK((obs.L >= 0).all().item<bool>(), s, "L holds negative irradiance; expected L >= 0");
  TORCH_CHECK(obs.M.defined() && obs.M.scalar_type() == torch::kBool && obs.M.dim() == 2 && obs.M.size(0) == n_p &&
                  obs.M.size(1) == m,
              s, "M has shape ", shape_string(obs.M), " and dtype ",
              obs.M.defined() ? c10::toString(obs.M.scalar_type()) : "none", "; expected bool [", n_p, ", ", m, "]");
}

int64_t PreparedObservations::n_values() const { return mask.sum().item<int64_t>() * channels(); }

PreparedObservations PreparedObservations::select(const torch::Tensor& points) const {
  PreparedObservations out;
  out.terms = terms.select(points);
  out.cosines = cosines.index_select(0, points);
  out.target = target.index_select(0, points);
  out.radiance = radiance.index_select(0, points);
  out.rho_obs = rho_obs.index_select(0, points);
  out.dm_weight = dm_weight.index_select(0, points);
  out.mask = mask.index_select(0, points);
  return out;
}

PreparedObservations PreparedObservations::select_images(const std::vector<int64_t>& images) const {
  for (int64_t j : images)
    TORCH_CHECK(j >= 0 && j < m(), "select_images: image ", j, " is outside [0, ", m(), ")");
  const auto idx = torch::tensor(images, torch::kInt64);
  auto pick = [&](const torch::Tensor& t) { return t.index_select(1, idx).contiguous(); };
  PreparedObservations out;
  out.terms = terms.select_images(idx);
  out.cosines = pick(cosines);
  out.target = pick(target);
  out.radiance = pick(radiance);
  out.rho_obs = pick(rho_obs);
  out.dm_weight = pick(dm_weight);
  out.mask = pick(mask);
  return out;
}

PreparedObservations PreparedObservations::to(torch::ScalarType dtype) const {
  if (dtype == this->dtype()) return *this;
  PreparedObservations out;
  out.terms = terms.to(dtype);
  out.cosines = cosines.to(dtype);
  out.target = target.to(dtype);
  out.radiance = radiance.to(dtype);
  out.rho_obs = rho_obs.to(dtype);
  out.dm_weight = dm_weight.to(dtype);
  out.mask = mask;
  return out;
}

PreparedObservations prepare(const Observations& obs, const BrdfOptions& options, const std::string& source) {
  validate(obs, source);
  PreparedObservations p;
  p.terms = make_observation_terms(obs.P, options);
  p.mask = obs.M;
  p.cosines = obs.P.clamp(0.0, 1.0).contiguous();
  auto Mf = obs.M.to(obs.I.scalar_type()).unsqueeze(-1);
  auto cos_i = obs.P.select(2, 0).clamp(0.0, 1.0).unsqueeze(-1);
  auto L = obs.L.expand_as(obs.I);
  p.target = (obs.I * Mf).contiguous();
  p.radiance = (L * cos_i * Mf).contiguous();
  auto Lcos = L * cos_i;
  auto dm_valid = obs.M & (cos_i.squeeze(-1) >= kMinDmCosine) & (Lcos > 0).all(-1);
  p.rho_obs = torch::where(dm_valid.unsqueeze(-1), obs.I / Lcos.clamp_min(1e-30), torch::zeros_like(obs.I))
                  .contiguous();
  p.dm_weight = (p.terms.cos_h * dm_valid.to(obs.I.scalar_type())).contiguous();
  return p;
}

}  // namespace den
