#include <den/train/app/material_truth.h>

#include <den/brdf/ndf_table.h>

#include <cmath>
#include <functional>
#include <limits>

namespace den {
namespace {

/// The injective map bases -> materials with the largest total count (counts [n_c, K]), by search over the
/// materials' choices of distinct bases (K is small: a handful of materials, n_c <= a dozen).
std::vector<int64_t> best_matching(const torch::Tensor& counts) {
  const int64_t n_c = counts.size(0), K = counts.size(1);
  auto a = counts.accessor<int64_t, 2>();
  std::vector<int64_t> basis_of(K, -1), best_of(K, -1);
  std::vector<bool> used(n_c, false);
  int64_t best = -1;
  std::function<void(int64_t, int64_t)> search = [&](int64_t k, int64_t total) {
    if (k == K) {
      if (total > best) best = total, best_of = basis_of;
      return;
    }
    for (int64_t c = 0; c < n_c; ++c) {
      if (used[c]) continue;
      used[c] = true, basis_of[k] = c;
      search(k + 1, total + a[c][k]);
      used[c] = false;
    }
    if (K > n_c) {  // more materials than bases: some material gets none
      basis_of[k] = -1;
      search(k + 1, total);
    }
  };
  search(0, 0);
  std::vector<int64_t> material_of(n_c, -1);
  for (int64_t k = 0; k < K; ++k)
    if (best_of[k] >= 0) material_of[best_of[k]] = k;
  return material_of;
}

/// Divide each row by its integral of D cos over the hemisphere at the samples `theta` (trapezoid in theta,
/// with the solid-angle factor 2 pi sin theta).
torch::Tensor normalised(const torch::Tensor& D, const torch::Tensor& theta) {
  auto f = D * (torch::cos(theta) * torch::sin(theta) * 2 * M_PI);
  auto dt = theta.narrow(0, 1, theta.numel() - 1) - theta.narrow(0, 0, theta.numel() - 1);
  auto integral = ((f.narrow(-1, 1, f.size(-1) - 1) + f.narrow(-1, 0, f.size(-1) - 1)) * 0.5 * dt).sum(-1, true);
  return D / integral.clamp_min(1e-300);
}

}  // namespace

MaterialComparison compare_materials(const torch::Tensor& z_in, const torch::Tensor& B_in, const Capture& c) {
  TORCH_CHECK(c.material_weights.defined(), "compare_materials: ", c.source, " has no material ground truth");
  auto z = z_in.to(torch::kFloat64);
  const auto& truth = c.material_weights;
  TORCH_CHECK(z.size(0) == truth.size(0), "compare_materials: z has ", z.size(0), " points; the ground truth ",
              truth.size(0));
  const int64_t n_c = z.size(1), K = truth.size(1);
  auto dominant = z.argmax(1), material = truth.argmax(1);
  auto counts = torch::zeros({n_c * K}, torch::kInt64);
  counts.index_add_(0, dominant * K + material, torch::ones_like(dominant));
  MaterialComparison out;
  out.material_of_basis = best_matching(counts.view({n_c, K}));
  auto map = torch::tensor(out.material_of_basis, torch::kInt64);
  out.material_accuracy = (map.index_select(0, dominant) == material).to(torch::kFloat64).mean().item<double>();

  out.ndf_rel_err.assign(K, std::numeric_limits<double>::quiet_NaN());
  out.ndf_rel_err_max = std::numeric_limits<double>::quiet_NaN();
  if (!B_in.defined()) return out;
  auto B = B_in.to(torch::kFloat64);
  const int64_t n_s = B.size(0) - 1;
  const auto& theta = c.ndf_theta;
  auto lookup = ndf_lookup(torch::cos(theta), n_s);
  auto table = interpolate_table(B.narrow(0, 0, n_s).mean(2), lookup);  // [n_theta, n_c], colours averaged
  auto d_true = normalised(c.material_ndfs, theta);                        // [K, n_theta]
  double worst = 0;
  for (int64_t k = 0; k < K; ++k) {
    auto core = (truth.select(1, k) >= 0.99).nonzero().squeeze(1);
    if (core.numel() == 0) continue;
    auto d_est = normalised(torch::matmul(z.index_select(0, core), table.t()), theta);  // [n_core, n_theta]
    auto err = (d_est - d_true[k]).norm(2, 1) / d_true[k].norm().clamp_min(1e-300);
    out.ndf_rel_err[k] = err.median().item<double>();
    worst = std::max(worst, out.ndf_rel_err[k]);
  }
  out.ndf_rel_err_max = worst;
  return out;
}

nlohmann::json material_metrics(const FittedSvbrdf& fit, const Capture& c) {
  if (!c.material_weights.defined()) return nullptr;
  auto state = fit.state();
  const torch::Tensor B = state.count("B") ? state.at("B") : torch::Tensor();
  const auto m = compare_materials(fit.weights(), B, c);
  nlohmann::json per = nlohmann::json::array();
  for (size_t k = 0; k < m.ndf_rel_err.size(); ++k)
    per.push_back({{"name", c.material_names[k]},
                   {"ndf_rel_err", std::isnan(m.ndf_rel_err[k]) ? nlohmann::json() : nlohmann::json(m.ndf_rel_err[k])}});
  return {{"material_accuracy", m.material_accuracy},
          {"material_of_basis", m.material_of_basis},
          {"ndf_rel_err", std::isnan(m.ndf_rel_err_max) ? nlohmann::json() : nlohmann::json(m.ndf_rel_err_max)},
          {"materials", per}};
}

}  // namespace den
