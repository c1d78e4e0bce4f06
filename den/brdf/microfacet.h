#pragma once
// The reflectance model of DESIGN.md 3 as plain tensor functions: the reference that autograd differentiates
// and the custom layers' kernels are checked against.
//
//   rho_c(i, o) = k_d,c / pi + D_c(theta_h) S_c(i) S_c(o) F_c(i.h) / (4 (i.n)(o.n)),
// evaluated in the stable form D_c (k_s / Lambda_c(i)) (k_s / Lambda_c(o)) F_c / 4.
#include <den/brdf/brdf_options.h>
#include <den/brdf/shadowing.h>

namespace den {

/// What the model needs from the geometry of each observation, computed once from P (independent of B*).
/// All tensors are [n_p, m]; those of a term that is off are undefined.
struct ObservationTerms {
  BrdfOptions options;
  TableLookup h;           ///< NDF lookup of theta_h (co-located: theta_i)
  TableLookup i;           ///< shadowing lookup of cos(theta_i)   (shadowing on)
  TableLookup o;           ///< shadowing lookup of cos(theta_o)   (shadowing on, not co-located)
  torch::Tensor schlick;   ///< (1 - i.h)^5                        (Fresnel on, not co-located)
  torch::Tensor inv_cos;   ///< 1 / (4 max(i.n, c) max(o.n, c))   (shadowing off), c = kMinCosine
  torch::Tensor cos_h;     ///< h.n: the DM layer's weight w

  int64_t n_p() const { return h.index.size(0); }
  int64_t m() const { return h.index.size(1); }
  /// The terms of the points in `points` (int64 [k]).
  ObservationTerms select(const torch::Tensor& points) const;
};

/// Build the terms from P: [n_p, m, 4] cosines (i.n, o.n, h.n, i.h), or [n_p, m, 1] (i.n) for a co-located
/// capture (options.colocated must then be true). Floating; cosines are clamped to [0, 1].
ObservationTerms make_observation_terms(const torch::Tensor& P, const BrdfOptions& options);

/// Check B* [n_s + 1, n_c, C] and F0 [n_c] against the options; returns n_c.
int64_t check_basis(const torch::Tensor& B, const torch::Tensor& f0, const BrdfOptions& options);

/// Every basis at every observation: [n_p, m, n_c, C] from B* [n_s + 1, n_c, C] (rows 0..n_s-1 the NDF,
/// row n_s k_d) and F0 [n_c]. detach_shadowing = true holds S fixed (computed from B*.detach()), the forward
/// whose gradient is Eq. 11; false differentiates through S too (the exact mode).
torch::Tensor eval_bases(const torch::Tensor& B, const torch::Tensor& f0, const ObservationTerms& terms,
                         const BrdfTables& tables, bool detach_shadowing);

/// The same with the shadow tables given (ignored when shadowing is off): S held at whatever B* `st` was
/// computed from. Finite differences of the Eq. 11 forward use it to keep S fixed while B* moves.
torch::Tensor eval_bases_with_shadow(const torch::Tensor& B, const torch::Tensor& f0, const ObservationTerms& terms,
                                     const ShadowTables& st);

/// The blended rendering I^ = (sum_c z_c rho_c) * radiance: z [n_p, n_c], rho_c [n_p, m, n_c, C],
/// radiance [n_p, m, C] = L (i.n) M (zero where masked). Returns [n_p, m, C].
torch::Tensor render(const torch::Tensor& z, const torch::Tensor& rho_c, const torch::Tensor& radiance);

/// Eq. 9: d [n_p, n_c] = sum_j sum_colour w (rho_c - rho~)^2 / sum_j w, w = M (h.n) [n_p, m] (zero where
/// masked), rho~ [n_p, m, C] the observed reflectance. A point with no valid observation gets d = 0.
torch::Tensor distance_measure(const torch::Tensor& rho_c, const torch::Tensor& rho_obs, const torch::Tensor& w);

}  // namespace den
