#pragma once
// ACLS: alternating constrained least squares in the manner of Alldrin, Zickler & Kriegman 2008 ("Photometric
// stereo with non-parametric and spatially-varying reflectance", docs/design.md 7), with the normals given (the
// cosines of the capture). Each point's BRDF is a non-negative blend of n_c non-parametric bivariate bases,
//
//   rho(x, i, o)_k = sum_c w_xc f_ck(theta_h, theta_d),   w >= 0, f >= 0,
//
// theta_h = acos(h.n), theta_d = acos(i.h), f_ck a table per basis c and colour channel k on a
// (theta_h, theta_d) grid, interpolated bilinearly. The weights are shared by the colour channels (they say
// where a material is; the tables carry its colour). The model is linear in w for fixed tables and linear in
// the table entries for fixed w, so the fit alternates two exact non-negative least squares, both solved by
// den::solve_nonnegative_qp (Bounds):
//   - w step: per point, K = n_c;
//   - table step: per colour channel, K = n_c * n_theta_h * n_theta_d, on the normal equations accumulated
//     observation by observation (each touches 4 grid cells per basis), plus a small first-difference
//     smoothness term that defines the cells no observation reaches.
// Unlike IO's weights, ACLS's do not sum to one: w and f share a scale per basis, fixed by mean_x w_xc = 1
// after every w step (the product, hence the fit, is unchanged).
//
// Grid: theta_h in [0, pi/2] sampled at theta_a = (pi/2) (a / (n_theta_h - 1))^2, the sqrt mapping den uses for
// its NDF (docs/design.md 3; fine near theta_h = 0 where specular lobes are narrow); theta_d uniform in [0, pi/2]
// (Fresnel and shadowing change slowly with theta_d, and a photometric-stereo rig only reaches theta_d up to
// half the largest light-to-view angle, so a coarse axis suffices and the rest is filled by the smoothness).
//
// Co-located captures (P [n_p, m, 1], i = o = h): theta_h = acos(i.n) still varies, theta_d = 0 for every
// observation; they are handled as such (only the theta_d = 0 column is observed and the model is univariate in
// theta_h, the other columns follow by smoothness and are never read by such a capture).
#include <den/train/baselines/acls_model.h>
#include <den/train/baselines/baseline.h>

namespace den {

struct AclsOptions {
  AclsOptions() = default;
  /// Table samples along theta_h (sqrt-mapped, see above), >= 2. 32: ~10 samples inside a lobe of alpha 0.15.
  TORCH_ARG(int64_t, n_theta_h) = 32;
  /// Table samples along theta_d (uniform in [0, pi/2]), >= 2. 16: a 6 degree step.
  TORCH_ARG(int64_t, n_theta_d) = 16;
  /// Weight of the first-difference smoothness term of the table step, relative to the mean diagonal of the
  /// data's normal matrix (unit-free), >= 0. It gives unobserved cells the values of their observed
  /// neighbours (without it they would be 0 by the solver's ridge, a black hole in the table) and barely
  /// biases the observed ones at 1e-3. Alldrin et al. also impose monotonicity in theta_h; not done here.
  TORCH_ARG(double, smoothness) = 1e-3;
};

/// Fit ACLS to the training observations (I [n_p, m, C], C = 1 or 3; P [n_p, m, 4] or co-located [n_p, m, 1];
/// float32 or float64; computed in float64). options: n_c bases, seed (k-means++ of the start), tolerance,
/// max_iterations, seconds, on_iteration (brdf and f0 only shape the k-means diffuse estimate). Start: k-means on
/// the per-point diffuse estimate (train/init.h), w one-hot from the labels, then a table step. One iteration =
/// w step + table step. The trace has the training MSE after the start and after every iteration.
std::unique_ptr<FittedSvbrdf> fit_acls(const PreparedObservations& train, const BaselineOptions& options,
                                       const AclsOptions& acls = AclsOptions());

}  // namespace den
