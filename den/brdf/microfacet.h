#pragma once
// The reflectance model of docs/design.md 3 as plain tensor functions: the reference that autograd differentiates
// and the custom layers' kernels are checked against (modules/ renders through the kernels).
//
//   rho_c(i, o) = k_d,c / pi + D_c(theta_h) S_c(i) S_c(o) F_c(i.h) / (4 (i.n)(o.n)),
// evaluated in the stable form D_c (k_s / Lambda_c(i)) (k_s / Lambda_c(o)) F_c / 4.
#include <den/brdf/observation_terms.h>
#include <den/model/tabulated_svbrdf.h>

namespace den {

/// How S enters a forward: held at the model's current table (the forward whose gradient is Eq. 11), or
/// computed from the table being evaluated and differentiated through (the exact mode).
enum class ShadowMode { Held, Exact };

/// Check B* [n_s + 1, n_c, C] and F0 [n_c] against the options; returns n_c.
int64_t check_basis(const torch::Tensor& B, const torch::Tensor& f0, const BrdfOptions& options);

/// Every basis of `model` at every observation: [n_p, m, n_c, C], in the model's dtype.
torch::Tensor eval_bases(const TabulatedSvbrdf& model, const ObservationTerms& terms,
                         ShadowMode mode = ShadowMode::Held);

/// The same with the table read from B (a tensor of the model's B* shape: a differentiable or perturbed copy;
/// F0 and the options are the model's). Held: S stays at model.shadow() however B moves, so finite differences
/// of the Eq. 11 forward see S fixed; Exact: S from B.
torch::Tensor eval_bases(const torch::Tensor& B, const TabulatedSvbrdf& model, const ObservationTerms& terms,
                         ShadowMode mode = ShadowMode::Held);

/// The blended rendering I^ = (sum_c z_c rho_c) * radiance: z [n_p, n_c], rho_c [n_p, m, n_c, C],
/// radiance [n_p, m, C] = L (i.n) M (zero where masked). Returns [n_p, m, C].
torch::Tensor render(const torch::Tensor& z, const torch::Tensor& rho_c, const torch::Tensor& radiance);

/// Eq. 9: d [n_p, n_c] = sum_j sum_colour w (rho_c - rho~)^2 / sum_j w, w = M (h.n) [n_p, m] (zero where
/// masked), rho~ [n_p, m, C] the observed reflectance. A point with no valid observation gets d = 0.
torch::Tensor distance_measure(const torch::Tensor& rho_c, const torch::Tensor& rho_obs, const torch::Tensor& w);

}  // namespace den
