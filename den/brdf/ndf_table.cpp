#include <den/brdf/ndf_table.h>

#include <den/util/checks.h>

#include <cmath>

namespace den {
namespace {
constexpr double kHalfPi = M_PI / 2.0;

// 8-point Gauss-Legendre on [-1, 1]: exact for polynomials up to degree 15, far finer than the smooth
// integrands met here vary over one table segment.
constexpr int kGaussPoints = 8;
constexpr double kGaussX[kGaussPoints] = {-0.9602898564975363, -0.7966664774136267, -0.5255324099163290,
                                          -0.1834346424956498, 0.1834346424956498,  0.5255324099163290,
                                          0.7966664774136267,  0.9602898564975363};
constexpr double kGaussW[kGaussPoints] = {0.1012285362903763, 0.2223810344533745, 0.3137066458778873,
                                          0.3626837833783620, 0.3626837833783620, 0.3137066458778873,
                                          0.2223810344533745, 0.1012285362903763};
}  // namespace

torch::Tensor ndf_sample_angles(int64_t n_s) {
  check_table_size(n_s, "n_s");
  auto u = torch::arange(n_s, torch::kFloat64) / static_cast<double>(n_s);
  return kHalfPi * u * u;
}

TableLookup ndf_lookup(const torch::Tensor& cos_theta_h, int64_t n_s) {
  check_table_size(n_s, "n_s");
  TORCH_CHECK(cos_theta_h.is_floating_point(), "ndf_lookup: cos_theta_h must be floating, got ",
              cos_theta_h.scalar_type());
  // Clamp before acos: rounding can push a normalised dot product just past 1.
  auto theta = torch::acos(cos_theta_h.clamp(0.0, 1.0));
  auto t = torch::sqrt(theta / kHalfPi) * static_cast<double>(n_s);
  auto index = t.floor().clamp_max(static_cast<double>(n_s - 1));
  // Past the last sample the table is flat: weight 0 keeps index + 1 unread.
  auto weight = (t - index).clamp(0.0, 1.0).masked_fill(index >= static_cast<double>(n_s - 1), 0.0);
  return {index.to(torch::kInt64), weight};
}

torch::Tensor interpolate_table(const torch::Tensor& table, const TableLookup& lookup) {
  const int64_t n = table.size(0);
  auto flat_index = lookup.index.reshape({-1});
  auto next_index = (flat_index + 1).clamp_max(n - 1);
  auto t0 = table.index_select(0, flat_index);
  auto t1 = table.index_select(0, next_index);
  std::vector<int64_t> wshape = {flat_index.size(0)};
  for (int64_t d = 1; d < table.dim(); ++d) wshape.push_back(1);
  auto w = lookup.weight.reshape(wshape).to(table.scalar_type());
  auto value = t0 + w * (t1 - t0);
  std::vector<int64_t> out_shape(lookup.index.sizes().begin(), lookup.index.sizes().end());
  for (int64_t d = 1; d < table.dim(); ++d) out_shape.push_back(table.size(d));
  return value.reshape(out_shape);
}

torch::Tensor integrate_against_table_basis(int64_t n_s,
                                            const std::function<torch::Tensor(const torch::Tensor&)>& f) {
  check_table_size(n_s, "n_s");
  // Segments [k/n_s, (k+1)/n_s] for k < n_s - 1 carry the hats of k and k + 1; the last segment
  // [(n_s-1)/n_s, 1] is flat at sample n_s - 1 (the clamp).
  const double h = 1.0 / static_cast<double>(n_s);
  std::vector<double> nodes, left_w, right_w;
  std::vector<int64_t> left_k;
  nodes.reserve(n_s * kGaussPoints);
  for (int64_t k = 0; k < n_s; ++k) {
    for (int g = 0; g < kGaussPoints; ++g) {
      const double s = 0.5 * (kGaussX[g] + 1.0);  // position in the segment, [0, 1]
      nodes.push_back((static_cast<double>(k) + s) * h);
      const double w = 0.5 * kGaussW[g] * h;
      left_k.push_back(k);
      if (k < n_s - 1) {
        left_w.push_back(w * (1.0 - s));
        right_w.push_back(w * s);
      } else {
        left_w.push_back(w);
        right_w.push_back(0.0);
      }
    }
  }
  const auto N = static_cast<int64_t>(nodes.size());
  auto u = torch::from_blob(nodes.data(), {N}, torch::kFloat64).clone();
  auto values = f(u);  // [N, R]
  TORCH_CHECK(values.dim() == 2 && values.size(0) == N, "integrate_against_table_basis: f must return [N, R]");
  const int64_t R = values.size(1);
  auto lw = torch::from_blob(left_w.data(), {N, 1}, torch::kFloat64).clone();
  auto rw = torch::from_blob(right_w.data(), {N, 1}, torch::kFloat64).clone();
  auto kk = torch::from_blob(left_k.data(), {N}, torch::kInt64).clone();
  auto out = torch::zeros({n_s + 1, R}, torch::kFloat64);
  out.index_add_(0, kk, values * lw);
  out.index_add_(0, kk + 1, values * rw);
  // Row n_s only ever receives weight 0 (the flat last segment): drop it.
  return out.narrow(0, 0, n_s).t().contiguous();
}

torch::Tensor specular_weights(int64_t n_s) {
  // k_s = 2 pi int_0^{pi/2} cos(theta) sin(theta) D(theta) dtheta, with theta = (pi/2) u^2, dtheta = pi u du.
  auto q = integrate_against_table_basis(n_s, [](const torch::Tensor& u) {
    auto theta = kHalfPi * u * u;
    return (2.0 * M_PI * M_PI * u * torch::cos(theta) * torch::sin(theta)).unsqueeze(1);
  });
  return q.squeeze(0);
}

torch::Tensor tabulate_ndf(int64_t n_s, const std::function<torch::Tensor(const torch::Tensor&)>& ndf) {
  return ndf(ndf_sample_angles(n_s));
}

torch::Tensor beckmann_ndf(const torch::Tensor& theta_h, double alpha) {
  TORCH_CHECK(alpha > 0.0, "beckmann_ndf: alpha must be > 0, got ", alpha);
  auto c = torch::cos(theta_h);
  auto t2 = torch::tan(theta_h).pow(2);
  auto d = torch::exp(-t2 / (alpha * alpha)) / (M_PI * alpha * alpha * c.pow(4));
  // At theta_h = pi/2 exactly cos^4 underflows to 0 while exp(-inf) is 0: the lobe's limit there is 0.
  return torch::where(c > 1e-12, d, torch::zeros_like(d));
}

torch::Tensor ggx_ndf(const torch::Tensor& theta_h, double alpha) {
  TORCH_CHECK(alpha > 0.0, "ggx_ndf: alpha must be > 0, got ", alpha);
  auto c2 = torch::cos(theta_h).pow(2);
  auto s2 = torch::sin(theta_h).pow(2);
  // alpha^2 / (pi cos^4 (alpha^2 + tan^2)^2) = alpha^2 / (pi (alpha^2 cos^2 + sin^2)^2): finite at pi/2.
  return (alpha * alpha) / (M_PI * (alpha * alpha * c2 + s2).pow(2));
}

}  // namespace den
