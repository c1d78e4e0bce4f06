#include <den/data/observations.h>
#include <den/data/observation_values.h>
#include <den/data/radiance.h>

#include <den/util/checks.h>
#include <den/util/gather_rows.h>

#include <functional>

namespace den {

namespace {
/// validate()'s value rules as tensor expressions, run only when the one pass (den/data/observation_values.h)
/// found a fault: they name it. The layout is already checked.
void explain_value_faults(const Observations& obs, const std::string& source) {
  const std::string s = source + ": ";
  check_finite(obs.I, (s + "I").c_str());
  check_finite(obs.P, (s + "P").c_str());
  check_finite(obs.L, (s + "L").c_str());
  TORCH_CHECK((obs.L >= 0).all().item<bool>(), s, "L holds negative irradiance; expected L >= 0");
  if (obs.V.defined()) {
    check_finite(obs.V, (s + "V").c_str());
    TORCH_CHECK(((obs.V >= 0) & (obs.V <= 1)).all().item<bool>(), s, "V holds values outside [0, 1]; expected the ",
                "light's visibility fraction");
  }
  TORCH_CHECK(false, s, "the observations hold invalid values");  // (the checks above name each rule the pass has)
}
}  // namespace

void validate(const Observations& obs, const std::string& source) {
  validate_layout(obs, source);
  if (observation_value_faults(obs).any()) explain_value_faults(obs, source);
}

int64_t PreparedObservations::n_values() const { return mask.sum().item<int64_t>() * channels(); }

namespace {
using TensorMap = std::function<torch::Tensor(const torch::Tensor&)>;

/// `p` with its per-observation tensors mapped: `per_point` for the [n_p, m] ones (the mask included),
/// `per_value` for the [n_p, m, K] ones; the terms as given.
PreparedObservations map_observations(const PreparedObservations& p, ObservationTerms terms,
                                      const TensorMap& per_point, const TensorMap& per_value) {
  auto values = [&](const torch::Tensor& t) { return t.defined() ? per_value(t) : t; };  // (cosines may be absent)
  PreparedObservations out;
  out.terms = std::move(terms);
  out.cosines = values(p.cosines);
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
  // Every field's rows in one pass (a training batch's gather): the same values as index_select on each.
  const auto fields = observation_fields(*this);
  std::vector<torch::Tensor> sources;
  for (const auto& f : fields) sources.push_back(f.second);
  const auto rows = gather_rows(sources, points);
  PreparedObservations out;
  out.terms.options = terms.options;
  for (size_t f = 0; f < fields.size(); ++f) set_observation_field(out, fields[f].first, rows[f]);
  return out;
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
  validate_layout(obs, source);
  TORCH_CHECK(obs.P.size(2) == 4 || options.colocated(), source, ": P has shape ", shape_string(obs.P),
              ": one cosine per observation describes a co-located capture; set BrdfOptions::colocated");
  // The values and their checks in one pass (den/data/observation_values.h); a fault is named as validate names it.
  auto v = observation_values(obs, options.colocated());
  if (v.faults.any()) explain_value_faults(obs, source);
  PreparedObservations p;
  p.terms = make_observation_terms_of_clamped(v.cosines, options);
  p.mask = obs.M;
  p.cosines = std::move(v.cosines);
  p.target = std::move(v.target);
  p.radiance = std::move(v.radiance);
  p.rho_obs = std::move(v.rho_obs);
  p.dm_weight = std::move(v.dm_weight);
  return p;
}

}  // namespace den
