#include <den/brdf/microfacet.h>

#include <den/util/checks.h>

namespace den {
namespace {
TableLookup select_lookup(const TableLookup& l, const torch::Tensor& points) {
  if (!l.index.defined()) return {};
  return {l.index.index_select(0, points), l.weight.index_select(0, points)};
}
torch::Tensor select_or_undefined(const torch::Tensor& t, const torch::Tensor& points) {
  return t.defined() ? t.index_select(0, points) : torch::Tensor();
}
}  // namespace

ObservationTerms ObservationTerms::select(const torch::Tensor& points) const {
  ObservationTerms out;
  out.options = options;
  out.h = select_lookup(h, points);
  out.i = select_lookup(i, points);
  out.o = select_lookup(o, points);
  out.schlick = select_or_undefined(schlick, points);
  out.inv_cos = select_or_undefined(inv_cos, points);
  out.cos_h = select_or_undefined(cos_h, points);
  return out;
}

ObservationTerms make_observation_terms(const torch::Tensor& P, const BrdfOptions& options) {
  check_finite(P, "P");
  TORCH_CHECK(P.dim() == 3 && (P.size(2) == 4 || P.size(2) == 1), "P has shape ", shape_string(P),
              "; expected [n_p, m, 4] (i.n, o.n, h.n, i.h) or [n_p, m, 1] (i.n, co-located)");
  TORCH_CHECK(P.size(2) == 4 || options.colocated(), "P has shape ", shape_string(P),
              ": one cosine per observation describes a co-located capture; set BrdfOptions::colocated");
  check_table_size(options.n_s(), "n_s");
  check_table_size(options.n_t(), "n_t");
  // Cosines of directions in the upper hemisphere: clamp rounding and back-facing values into [0, 1].
  auto P01 = P.clamp(0.0, 1.0);
  auto cos_i = P01.select(2, 0);
  ObservationTerms t;
  t.options = options;
  // Co-located: h = i = o, so theta_h = theta_i and i.h = 1.
  auto cos_o = options.colocated() ? cos_i : P01.select(2, 1);
  t.cos_h = options.colocated() ? cos_i : P01.select(2, 2);
  t.h = ndf_lookup(t.cos_h, options.n_s());
  if (options.shadowing()) {
    t.i = shadow_lookup(cos_i, options.n_t());
    if (!options.colocated()) t.o = shadow_lookup(cos_o, options.n_t());
  } else {
    t.inv_cos = 0.25 / (cos_i.clamp_min(kMinCosine) * cos_o.clamp_min(kMinCosine));
  }
  if (options.fresnel() && !options.colocated()) t.schlick = (1.0 - P01.select(2, 3)).pow(5);
  return t;
}

int64_t check_basis(const torch::Tensor& B, const torch::Tensor& f0, const BrdfOptions& options) {
  TORCH_CHECK(B.defined() && B.dim() == 3 && B.size(0) == options.n_s() + 1 && (B.size(2) == 1 || B.size(2) == 3),
              "B has shape ", shape_string(B), "; expected [n_s + 1, n_c, C] = [", options.n_s() + 1,
              ", n_c, 1 or 3]");
  TORCH_CHECK(B.is_floating_point(), "B must be float32 or float64, got ", B.scalar_type());
  const int64_t n_c = B.size(1);
  TORCH_CHECK(n_c >= 1, "B has n_c = 0 bases; expected at least 1");
  TORCH_CHECK(f0.defined() && f0.dim() == 1 && f0.size(0) == n_c, "F0 has shape ", shape_string(f0),
              "; expected [n_c] = [", n_c, "]");
  return n_c;
}

torch::Tensor eval_bases(const torch::Tensor& B, const torch::Tensor& f0, const ObservationTerms& terms,
                         const BrdfTables& tables, bool detach_shadowing) {
  ShadowTables st;
  if (terms.options.shadowing()) {
    check_basis(B, f0, terms.options);
    auto D = B.narrow(0, 0, terms.options.n_s());
    st = shadow_tables(detach_shadowing ? D.detach() : D, tables);
  }
  return eval_bases_with_shadow(B, f0, terms, st);
}

torch::Tensor eval_bases_with_shadow(const torch::Tensor& B, const torch::Tensor& f0, const ObservationTerms& terms,
                                     const ShadowTables& st) {
  const auto& opt = terms.options;
  check_basis(B, f0, opt);
  const int64_t n_s = opt.n_s();
  auto D = B.narrow(0, 0, n_s);     // [n_s, n_c, C]
  auto k_d = B.select(0, n_s);      // [n_c, C]
  auto D_h = interpolate_table(D, terms.h);  // [n_p, m, n_c, C]
  torch::Tensor specular;
  if (opt.shadowing()) {
    TORCH_CHECK(st.ks.defined() && st.lambda.defined(), "eval_bases_with_shadow: shadowing is on but no shadow tables given");
    // S(k) / (k.n) = k_s / Lambda(k): the (i.n)(o.n) of Eq. 7 cancel analytically (DESIGN.md 3).
    auto r_i = st.ks / interpolate_table(st.lambda, terms.i);
    auto r_o = opt.colocated() ? r_i : st.ks / interpolate_table(st.lambda, terms.o);
    specular = D_h * (0.25 * r_i * r_o);
  } else {
    specular = D_h * terms.inv_cos.to(B.scalar_type()).unsqueeze(-1).unsqueeze(-1);
  }
  if (terms.schlick.defined()) {
    auto f0b = f0.to(B.scalar_type());
    auto F = f0b + (1.0 - f0b) * terms.schlick.to(B.scalar_type()).unsqueeze(-1);  // [n_p, m, n_c]
    specular = specular * F.unsqueeze(-1);
  }
  return k_d / M_PI + specular;
}

torch::Tensor render(const torch::Tensor& z, const torch::Tensor& rho_c, const torch::Tensor& radiance) {
  auto rho = (rho_c * z.unsqueeze(1).unsqueeze(-1)).sum(2);  // [n_p, m, C]
  return rho * radiance;
}

torch::Tensor distance_measure(const torch::Tensor& rho_c, const torch::Tensor& rho_obs, const torch::Tensor& w) {
  auto diff = rho_c - rho_obs.unsqueeze(2);                       // [n_p, m, n_c, C]
  auto num = (diff * diff).sum(-1).mul(w.unsqueeze(-1)).sum(1);   // [n_p, n_c]
  // A point with no valid observation has num = 0 too: the floor gives it d = 0 instead of 0 / 0.
  auto den = w.sum(1, true).clamp_min(1e-30);
  return num / den;
}

}  // namespace den
