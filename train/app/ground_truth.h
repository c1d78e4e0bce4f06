#pragma once
// Comparing a fitted SVBRDF with a known answer (synthetic captures): the bases are recovered in arbitrary
// order, so they are matched to the true ones first.
#include <torch/torch.h>

#include <vector>

namespace den {

struct BasisMatch {
  std::vector<int64_t> permutation;  ///< estimated basis permutation[c] corresponds to true basis c
  double z_mae = 0;                  ///< mean |z_est - z_true| over points and bases, after matching
  double kd_rel_err = 0;  ///< max over bases and colours of |k_d est - true| / max true k_d
  double ks_rel_err = 0;  ///< max over bases and colours of |k_s est - true| / max true k_s (k_s = q . D)
};

/// Match estimated weights z_est [n_p, n_c] to z_true [n_p, n_c] by the permutation with the least z error
/// (exhaustive up to n_c = 7, greedy above), then compare B_est and B_true [n_s + 1, n_c, C].
BasisMatch match_bases(const torch::Tensor& z_est, const torch::Tensor& z_true, const torch::Tensor& B_est,
                       const torch::Tensor& B_true);

/// The per-point SVBRDF against the truth, which unlike the bases themselves is identifiable: a blend of bases
/// can be re-expressed by other non-negative bases and weights that render identically, while the per-point
/// blended table sum_c z_xc B_c cannot.
struct SvbrdfError {
  double kd_rel_err = 0;   ///< mean over points and channels of |k_d(x) est - true|, over the mean true k_d
  double ndf_rel_err = 0;  ///< |D(x) est - true| / |D(x) true| (L2 over points, channels and the samples with
                           ///< theta_h <= max_theta_h, where every point has observations)
};

SvbrdfError compare_svbrdf(const torch::Tensor& z_est, const torch::Tensor& B_est, const torch::Tensor& z_true,
                           const torch::Tensor& B_true, double max_theta_h);

}  // namespace den
