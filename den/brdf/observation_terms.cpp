#include <den/brdf/observation_terms.h>

#include <den/brdf/fresnel.h>
#include <den/util/checks.h>

#include <sstream>

namespace den {
namespace {
using TensorMap = std::function<torch::Tensor(const torch::Tensor&)>;

TableLookup map_lookup(const TableLookup& l, const TensorMap& index_map, const TensorMap& weight_map) {
  if (!l.index.defined()) return {};
  return {index_map(l.index), weight_map(l.weight)};
}

torch::Tensor map_or_undefined(const torch::Tensor& t, const TensorMap& f) { return t.defined() ? f(t) : t; }

ObservationTerms map_terms(const ObservationTerms& t, const TensorMap& index_map, const TensorMap& value_map) {
  ObservationTerms out;
  out.options = t.options;
  out.h = map_lookup(t.h, index_map, value_map);
  out.i = map_lookup(t.i, index_map, value_map);
  out.o = map_lookup(t.o, index_map, value_map);
  out.schlick = map_or_undefined(t.schlick, value_map);
  out.inv_cos = map_or_undefined(t.inv_cos, value_map);
  out.cos_h = map_or_undefined(t.cos_h, value_map);
  return out;
}
}  // namespace

ObservationTerms ObservationTerms::select(const torch::Tensor& points) const {
  auto pick = [&](const torch::Tensor& x) { return x.index_select(0, points); };
  return map_terms(*this, pick, pick);
}

ObservationTerms ObservationTerms::select_images(const torch::Tensor& images) const {
  auto pick = [&](const torch::Tensor& x) { return x.index_select(1, images).contiguous(); };
  return map_terms(*this, pick, pick);
}

ObservationTerms ObservationTerms::gather_observations(const torch::Tensor& order) const {
  auto pick = [&](const torch::Tensor& x) { return x.gather(1, order).contiguous(); };
  return map_terms(*this, pick, pick);
}

ObservationTerms ObservationTerms::to(torch::ScalarType dtype) const {
  return map_terms(*this, [](const torch::Tensor& x) { return x; },
                   [&](const torch::Tensor& x) { return x.to(dtype); });
}

ObservationTerms make_observation_terms(const torch::Tensor& P, const BrdfOptions& options) {
  check_finite(P, "P");
  TORCH_CHECK(P.dim() == 3 && (P.size(2) == 4 || P.size(2) == 1), "P has shape ", shape_string(P),
              "; expected [n_p, m, 4] (i.n, o.n, h.n, i.h) or [n_p, m, 1] (i.n, co-located)");
  // Cosines of directions in the upper hemisphere: clamp rounding and back-facing values into [0, 1].
  return make_observation_terms_of_clamped(P.clamp(0.0, 1.0), options);
}

ObservationTerms make_observation_terms_of_clamped(const torch::Tensor& P01, const BrdfOptions& options) {
  TORCH_CHECK(P01.dim() == 3 && (P01.size(2) == 4 || P01.size(2) == 1), "P has shape ", shape_string(P01),
              "; expected [n_p, m, 4] (i.n, o.n, h.n, i.h) or [n_p, m, 1] (i.n, co-located)");
  TORCH_CHECK(P01.size(2) == 4 || options.colocated(), "P has shape ", shape_string(P01),
              ": one cosine per observation describes a co-located capture; set BrdfOptions::colocated");
  check_table_size(options.n_s(), "n_s");
  check_table_size(options.n_t(), "n_t");
  auto cos_i = P01.select(2, 0);
  ObservationTerms t;
  t.options = options;
  // Co-located: h = i = o, so theta_h = theta_i and i.h = 1.
  auto cos_o = options.colocated() ? cos_i : P01.select(2, 1);
  // Contiguous: gathered with every batch, and a view would keep all of P01 alive.
  t.cos_h = (options.colocated() ? cos_i : P01.select(2, 2)).contiguous();
  t.h = ndf_lookup(t.cos_h, options.n_s());
  if (options.shadowing()) {
    t.i = shadow_lookup(cos_i, options.n_t());
    if (!options.colocated()) t.o = shadow_lookup(cos_o, options.n_t());
  } else {
    t.inv_cos = 0.25 / (cos_i.clamp_min(kMinCosine) * cos_o.clamp_min(kMinCosine));
  }
  if (options.fresnel() && !options.colocated()) t.schlick = schlick_weight(P01.select(2, 3));
  return t;
}

bool same_model_terms(const BrdfOptions& a, const BrdfOptions& b) {
  return a.n_s() == b.n_s() && a.n_t() == b.n_t() && a.shadowing() == b.shadowing() && a.fresnel() == b.fresnel() &&
         a.colocated() == b.colocated();
}

std::string describe(const BrdfOptions& o) {
  std::ostringstream os;
  os << "n_s " << o.n_s() << ", n_t " << o.n_t() << ", shadowing " << (o.shadowing() ? "on" : "off")
     << ", Fresnel " << (o.fresnel() ? "on" : "off") << ", " << (o.colocated() ? "co-located" : "general");
  return os.str();
}

}  // namespace den
