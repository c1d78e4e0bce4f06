#include <den/brdf/microfacet.h>

#include <den/brdf/fresnel.h>
#include <den/util/checks.h>

namespace den {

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

torch::Tensor eval_bases(const TabulatedSvbrdf& model, const ObservationTerms& terms, ShadowMode mode) {
  return eval_bases(model.basis(), model, terms, mode);
}

torch::Tensor eval_bases(const torch::Tensor& B, const TabulatedSvbrdf& model, const ObservationTerms& terms,
                         ShadowMode mode) {
  const auto& opt = model.options();
  const auto f0 = model.f0().to(B.scalar_type());
  check_basis(B, f0, opt);
  TORCH_CHECK(B.sizes() == model.basis().sizes(), "B has shape ", shape_string(B), "; expected the model's ",
              shape_string(model.basis()));
  model.check_terms(terms, "eval_bases");
  const int64_t n_s = opt.n_s();
  auto D = B.narrow(0, 0, n_s);     // [n_s, n_c, C]
  auto k_d = B.select(0, n_s);      // [n_c, C]
  auto D_h = interpolate_table(D, terms.h);  // [n_p, m, n_c, C]
  torch::Tensor specular;
  if (opt.shadowing()) {
    // Exact: S from the table being evaluated, differentiable (shadow_tables casts the model's quadratures to
    // D's dtype); Held: the model's cached S.
    const ShadowTables st = mode == ShadowMode::Exact ? shadow_tables(D, model.tables()) : model.shadow();
    // S(k) / (k.n) = k_s / Lambda(k): the (i.n)(o.n) of Eq. 7 cancel analytically (docs/design.md 3).
    auto ks = st.ks.to(B.scalar_type());
    auto lambda = st.lambda.to(B.scalar_type());
    auto r_i = ks / interpolate_table(lambda, terms.i);
    auto r_o = opt.colocated() ? r_i : ks / interpolate_table(lambda, terms.o);
    specular = D_h * (0.25 * r_i * r_o);
  } else {
    specular = D_h * terms.inv_cos.to(B.scalar_type()).unsqueeze(-1).unsqueeze(-1);
  }
  if (terms.schlick.defined()) {
    auto F = schlick_fresnel(f0, terms.schlick.to(B.scalar_type()).unsqueeze(-1));  // [n_p, m, n_c]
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
