#include <den/train/app/ground_truth.h>

#include <den/brdf/ndf_table.h>

#include <algorithm>
#include <numeric>

namespace den {

BasisMatch match_bases(const torch::Tensor& z_est_in, const torch::Tensor& z_true_in, const torch::Tensor& B_est_in,
                       const torch::Tensor& B_true_in) {
  auto z_est = z_est_in.to(torch::kFloat64), z_true = z_true_in.to(torch::kFloat64);
  auto B_est = B_est_in.to(torch::kFloat64), B_true = B_true_in.to(torch::kFloat64);
  TORCH_CHECK(z_est.sizes() == z_true.sizes(), "match_bases: z_est ", z_est.sizes(), " and z_true ", z_true.sizes(),
              " differ; expected the same [n_p, n_c]");
  const int64_t n_c = z_true.size(1);
  // cost[e][t] = mean |z_est[:, e] - z_true[:, t]|
  auto cost = (z_est.unsqueeze(2) - z_true.unsqueeze(1)).abs().mean(0);  // [n_c, n_c]
  auto ca = cost.accessor<double, 2>();
  std::vector<int64_t> perm(n_c);
  std::iota(perm.begin(), perm.end(), 0);
  std::vector<int64_t> best = perm;
  if (n_c <= 7) {
    double best_cost = std::numeric_limits<double>::infinity();
    do {
      double s = 0;
      for (int64_t t = 0; t < n_c; ++t) s += ca[perm[t]][t];
      if (s < best_cost) {
        best_cost = s;
        best = perm;
      }
    } while (std::next_permutation(perm.begin(), perm.end()));
  } else {
    std::vector<bool> used(n_c, false);
    for (int64_t t = 0; t < n_c; ++t) {
      int64_t pick = -1;
      for (int64_t e = 0; e < n_c; ++e)
        if (!used[e] && (pick < 0 || ca[e][t] < ca[pick][t])) pick = e;
      used[pick] = true;
      best[t] = pick;
    }
  }
  BasisMatch m;
  m.permutation = best;
  auto index = torch::tensor(best, torch::kInt64);
  m.z_mae = (z_est.index_select(1, index) - z_true).abs().mean().item<double>();
  const int64_t n_s = B_true.size(0) - 1;
  auto B_perm = B_est.index_select(1, index);
  // Relative to the largest true albedo: a channel of albedo 0.05 is not judged against itself.
  auto kd_err = (B_perm[n_s] - B_true[n_s]).abs() / B_true[n_s].abs().max().clamp_min(1e-6);
  m.kd_rel_err = kd_err.max().item<double>();
  auto q = specular_weights(n_s).view({n_s, 1, 1});
  auto ks_est = (B_perm.narrow(0, 0, n_s) * q).sum(0);
  auto ks_true = (B_true.narrow(0, 0, n_s) * q).sum(0);
  m.ks_rel_err = ((ks_est - ks_true).abs() / ks_true.abs().max().clamp_min(1e-6)).max().item<double>();
  return m;
}

SvbrdfError compare_svbrdf(const torch::Tensor& z_est, const torch::Tensor& B_est, const torch::Tensor& z_true,
                           const torch::Tensor& B_true, double max_theta_h) {
  auto blend = [](const torch::Tensor& z, const torch::Tensor& B) {  // [n_p, n_s + 1, C]
    return torch::einsum("pc,kcd->pkd", {z.to(torch::kFloat64), B.to(torch::kFloat64)});
  };
  auto est = blend(z_est, B_est), truth = blend(z_true, B_true);
  const int64_t n_s = B_true.size(0) - 1;
  SvbrdfError e;
  auto kd_est = est.select(1, n_s), kd_true = truth.select(1, n_s);
  e.kd_rel_err = ((kd_est - kd_true).abs().mean() / kd_true.abs().mean().clamp_min(1e-12)).item<double>();
  const auto theta = ndf_sample_angles(n_s);
  const int64_t k_max = std::max<int64_t>(1, (theta <= max_theta_h).sum().item<int64_t>());
  auto d_est = est.narrow(1, 0, k_max), d_true = truth.narrow(1, 0, k_max);
  e.ndf_rel_err = ((d_est - d_true).norm() / d_true.norm().clamp_min(1e-12)).item<double>();
  return e;
}

}  // namespace den
