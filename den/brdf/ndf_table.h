#pragma once
// The tabulated NDF of docs/design.md 3: n_s samples at u_k = k / n_s with theta_h = (pi/2) u^2 (the sqrt mapping of
// MERL), linear in u between samples and clamped past the last one, and k_s = q . D by quadrature of that
// interpolant (Eq. 3).
#include <torch/torch.h>

namespace den {

/// A lookup into a table sampled at u_k = k / n: entry `index` and weight of entry index + 1
/// (value = (1 - weight) T[index] + weight T[index + 1]). weight is 0 at and past the last sample, so
/// index + 1 is never read there.
struct TableLookup {
  torch::Tensor index;   ///< int64, any shape
  torch::Tensor weight;  ///< floating, same shape, in [0, 1]
};

/// theta_h of each NDF sample: [n_s] float64, theta_k = (pi/2) (k / n_s)^2.
torch::Tensor ndf_sample_angles(int64_t n_s);

/// The NDF lookup for cos(theta_h) (any shape, floating; values clamped to [0, 1]) into an n_s-sample table.
/// The weight has cos_theta_h's dtype.
TableLookup ndf_lookup(const torch::Tensor& cos_theta_h, int64_t n_s);

/// Interpolate `table` [n, ...] at `lookup` (shape X): returns [X..., table.sizes()[1:]...]. Differentiable in
/// table (autograd scatters into the two samples), the plain-tensor reference of the kernels' lookup.
torch::Tensor interpolate_table(const torch::Tensor& table, const TableLookup& lookup);

/// Quadrature weights q [n_s] (float64) with k_s = integral over the hemisphere of (h.n) D(h) dw_h = q . D for the
/// piecewise-linear-in-u interpolant D of an n_s-sample table. Gauss-Legendre per table segment, so q is exact
/// for the interpolant to float64 rounding.
torch::Tensor specular_weights(int64_t n_s);

/// The table of an analytic isotropic NDF: D_k = scale * ndf(theta_k). `ndf` maps theta_h [n_s] (float64) to D.
torch::Tensor tabulate_ndf(int64_t n_s, const std::function<torch::Tensor(const torch::Tensor&)>& ndf);

/// Normalised Beckmann NDF, exp(-tan^2/alpha^2) / (pi alpha^2 cos^4); integral of (h.n) D dw = 1.
torch::Tensor beckmann_ndf(const torch::Tensor& theta_h, double alpha);
/// Normalised GGX (Trowbridge-Reitz) NDF, alpha^2 / (pi cos^4 (alpha^2 + tan^2)^2); integral of (h.n) D dw = 1.
torch::Tensor ggx_ndf(const torch::Tensor& theta_h, double alpha);

/// Integrate f(u) * hat_k(u) over u in [0, 1] for every table sample k, where hat_k is sample k's
/// interpolation basis function (piecewise linear in u, flat past the last sample). f maps u [N] (float64) to
/// [N, R]; the result is [R, n_s]. Shared by the k_s weights and the shadowing matrix.
torch::Tensor integrate_against_table_basis(int64_t n_s,
                                            const std::function<torch::Tensor(const torch::Tensor&)>& f);

}  // namespace den
