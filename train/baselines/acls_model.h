#pragma once
// ACLS's fitted SVBRDF (train/baselines/acls.h fits it): each point a non-negative blend of n_c non-parametric
// bivariate bases, rho(x, i, o)_k = sum_c w_xc f_ck(theta_h, theta_d), f_ck a table per basis and colour on a
// (theta_h, theta_d) grid, interpolated bilinearly. theta_h is sampled at (pi/2) (a / (n_theta_h - 1))^2 (the
// sqrt mapping of den's NDF), theta_d uniformly in [0, pi/2].
#include <den/train/fitted_svbrdf.h>

#include <utility>
#include <vector>

namespace den {

/// The bilinear lookup of every observation into the (theta_h, theta_d) grid: 4 cell indices a * n_d + b and
/// their weights, [n_p, m, 4] each.
struct BivariateLookup {
  torch::Tensor cell;    ///< int64
  torch::Tensor weight;  ///< float64, sums to 1 over the last dimension
};

/// The lookup of the cosines P [n_p, m, 4] (h.n and i.h are read), or co-located [n_p, m, 1] (theta_d = 0).
BivariateLookup grid_lookup(const torch::Tensor& P, int64_t n_h, int64_t n_d);

/// Point ranges [begin, end) of about 2^14 observations each (bounds the temporaries of a pass).
std::vector<std::pair<int64_t, int64_t>> point_chunks(int64_t n_p, int64_t m);

/// The bases' values at the observations of points [p0, p1): [p1 - p0, m, C, n_c]; tables [n_c, C, n_h, n_d].
torch::Tensor basis_values(const torch::Tensor& tables, const BivariateLookup& l, int64_t p0, int64_t p1);

/// I^ [n_p, m, C] (float64) of weights w [n_p, n_c] and tables, R the radiance L (i.n) M [n_p, m, C].
torch::Tensor render_bivariate(const BivariateLookup& lookup, const torch::Tensor& R, const torch::Tensor& w,
                               const torch::Tensor& tables);

/// The fit of weights w [n_p, n_c] >= 0 over tables [n_c, C, n_theta_h, n_theta_d] >= 0, both float64.
std::unique_ptr<FittedSvbrdf> make_acls_fit(torch::Tensor w, torch::Tensor tables);

/// Rebuild an ACLS fit from FittedSvbrdf::state(): "weights" [n_p, n_c] and "tables"
/// [n_c, C, n_theta_h, n_theta_d] (C = 1 or 3, n_theta_h, n_theta_d >= 2), both floating, finite and >= 0.
/// Throws naming the field that is missing or wrong and the shape expected.
std::unique_ptr<FittedSvbrdf> load_acls(const std::map<std::string, torch::Tensor>& state);

}  // namespace den
