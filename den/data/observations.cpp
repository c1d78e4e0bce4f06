#include <den/data/observations.h>
#include <den/data/radiance.h>

#include <den/util/checks.h>

#include <functional>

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
  if (obs.V.defined()) {
    check_finite(obs.V, (s + "V").c_str());
    check_shape(obs.V, (s + "V").c_str(), {n_p, m}, "[n_p, m]");
    check_same_dtype(obs.I, (s + "I").c_str(), obs.V, "V");
    TORCH_CHECK(((obs.V >= 0) & (obs.V <= 1)).all().item<bool>(), s, "V holds values outside [0, 1]; expected the ",
                "light's visibility fraction");
  }
}

int64_t PreparedObservations::n_values() const { return mask.sum().item<int64_t>() * channels(); }

namespace {
using TensorMap = std::function<torch::Tensor(const torch::Tensor&)>;

/// `p` with its per-observation tensors mapped: `per_point` for the [n_p, m] ones (the mask included),
/// `per_value` for the [n_p, m, K] ones; the terms as given.
PreparedObservations map_observations(const PreparedObservations& p, ObservationTerms terms,
                                      const TensorMap& per_point, const TensorMap& per_value) {
  PreparedObservations out;
  out.terms = std::move(terms);
  out.cosines = per_value(p.cosines);
  out.target = per_value(p.target);
  out.radiance = per_value(p.radiance);
  out.rho_obs = per_value(p.rho_obs);
  out.dm_weight = per_point(p.dm_weight);
  out.mask = per_point(p.mask);
  return out;
}
}  // namespace

std::vector<std::pair<std::string, torch::Tensor>> observation_fields(const PreparedObservations& p) {
  const std::vector<std::pair<std::string, torch::Tensor>> all{
      {"target", p.target},         {"radiance", p.radiance}, {"rho_obs", p.rho_obs}, {"dm_weight", p.dm_weight},
      {"mask", p.mask},             {"cosines", p.cosines},   {"h.index", p.terms.h.index},
      {"h.weight", p.terms.h.weight}, {"i.index", p.terms.i.index}, {"i.weight", p.terms.i.weight},
      {"o.index", p.terms.o.index}, {"o.weight", p.terms.o.weight}, {"schlick", p.terms.schlick},
      {"inv_cos", p.terms.inv_cos}, {"cos_h", p.terms.cos_h}};
  std::vector<std::pair<std::string, torch::Tensor>> out;
  for (const auto& [name, t] : all)
    if (t.defined()) out.emplace_back(name, t);
  return out;
}

void set_observation_field(PreparedObservations& p, const std::string& name, torch::Tensor t) {
  if (name == "target") p.target = t;
  else if (name == "radiance") p.radiance = t;
  else if (name == "rho_obs") p.rho_obs = t;
  else if (name == "dm_weight") p.dm_weight = t;
  else if (name == "mask") p.mask = t;
  else if (name == "cosines") p.cosines = t;
  else if (name == "h.index") p.terms.h.index = t;
  else if (name == "h.weight") p.terms.h.weight = t;
  else if (name == "i.index") p.terms.i.index = t;
  else if (name == "i.weight") p.terms.i.weight = t;
  else if (name == "o.index") p.terms.o.index = t;
  else if (name == "o.weight") p.terms.o.weight = t;
  else if (name == "schlick") p.terms.schlick = t;
  else if (name == "inv_cos") p.terms.inv_cos = t;
  else if (name == "cos_h") p.terms.cos_h = t;
  else TORCH_CHECK(false, "set_observation_field: unknown field '", name, "'");
}

bool known_observation_field(const std::string& name) {
  for (const char* n : {"target", "radiance", "rho_obs", "dm_weight", "mask", "cosines", "h.index", "h.weight",
                        "i.index", "i.weight", "o.index", "o.weight", "schlick", "inv_cos", "cos_h"})
    if (name == n) return true;
  return false;
}

bool is_lookup_index(const std::string& name) { return name.size() > 6 && name.compare(name.size() - 6, 6, ".index") == 0; }

PreparedObservations PreparedObservations::select(const torch::Tensor& points) const {
  auto pick = [&](const torch::Tensor& t) { return t.index_select(0, points); };
  return map_observations(*this, terms.select(points), pick, pick);
}

PreparedObservations PreparedObservations::select_images(const std::vector<int64_t>& images) const {
  for (int64_t j : images)
    TORCH_CHECK(j >= 0 && j < m(), "select_images: image ", j, " is outside [0, ", m(), ")");
  const auto idx = torch::tensor(images, torch::kInt64);
  auto pick = [&](const torch::Tensor& t) { return t.index_select(1, idx).contiguous(); };
  return map_observations(*this, terms.select_images(idx), pick, pick);
}

PreparedObservations PreparedObservations::compacted() const {
  // A stable sort of ~M puts each row's valid observations first, in their original order.
  auto order = std::get<1>(torch::sort((~mask).to(torch::kUInt8), /*stable=*/true, /*dim=*/1, /*descending=*/false));
  const int64_t m_kept = std::max<int64_t>(1, mask.sum(1).max().item<int64_t>());
  order = order.narrow(1, 0, m_kept).contiguous();
  auto pick = [&](const torch::Tensor& t) { return t.gather(1, order).contiguous(); };
  auto pick3 = [&](const torch::Tensor& t) {
    return t.gather(1, order.unsqueeze(2).expand({-1, -1, t.size(2)})).contiguous();
  };
  return map_observations(*this, terms.gather_observations(order), pick, pick3);
}

PreparedObservations PreparedObservations::to(torch::ScalarType dtype) const {
  if (dtype == this->dtype()) return *this;
  auto convert = [&](const torch::Tensor& t) { return t.scalar_type() == torch::kBool ? t : t.to(dtype); };
  return map_observations(*this, terms.to(dtype), convert, convert);
}

torch::Tensor radiance(const Observations& obs, bool visibility) {
  auto Mf = obs.M.to(obs.I.scalar_type()).unsqueeze(-1);
  auto cos_i = obs.P.select(2, 0).clamp(0.0, 1.0).unsqueeze(-1);
  auto L = obs.L.expand_as(obs.I);
  if (visibility && obs.V.defined()) L = L * obs.V.unsqueeze(-1);  // a shadowed light is a dimmer light
  return (L * cos_i * Mf).contiguous();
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
  if (obs.V.defined()) L = L * obs.V.unsqueeze(-1);  // a shadowed light is a dimmer light (DESIGN.md 9)
  p.target = (obs.I * Mf).contiguous();
  p.radiance = radiance(obs);
  auto Lcos = L * cos_i;
  auto dm_valid = obs.M & (cos_i.squeeze(-1) >= kMinDmCosine) & (Lcos > 0).all(-1);
  p.rho_obs = torch::where(dm_valid.unsqueeze(-1), obs.I / Lcos.clamp_min(1e-30), torch::zeros_like(obs.I))
                  .contiguous();
  p.dm_weight = (p.terms.cos_h * dm_valid.to(obs.I.scalar_type())).contiguous();
  return p;
}

}  // namespace den
