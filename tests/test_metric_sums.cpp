// den fit's metric sums in one pass (train/app/metric_sums.h) against the tensor expressions they replaced.
#include <den/train/app/metric_sums.h>

#include <ATen/Parallel.h>
#include <gtest/gtest.h>

namespace {

/// A rendering and observations with masked values (0 in both), shadow-like observations (the photo far darker
/// than the rendering) and ordinary ones.
std::pair<torch::Tensor, den::PreparedObservations> metric_case(torch::ScalarType dtype, int64_t C, uint64_t seed) {
  auto gen = at::detail::createCPUGenerator(seed);
  const int64_t n_p = 1031, m = 9;
  const auto opt = torch::TensorOptions().dtype(dtype);
  den::PreparedObservations obs;
  obs.mask = torch::rand({n_p, m}, gen, opt) > 0.15;
  auto Mf = obs.mask.to(dtype).unsqueeze(-1);
  auto rendered = torch::rand({n_p, m, C}, gen, opt) * Mf;
  auto dark = (torch::rand({n_p, m, 1}, gen, opt) < 0.1).to(dtype);  // ~10 % of the photos 20x darker
  obs.target = (rendered * (1 + 0.1 * torch::randn({n_p, m, C}, gen, opt)) * (1 - 0.95 * dark)).clamp_min(0) * Mf;
  return {rendered, obs};
}

TEST(MetricSums, MatchTheSquaredErrorPerImageAndShadowLikeSumsAsTensorExpressions) {
  at::set_num_threads(2);
  for (auto dtype : {torch::kFloat32, torch::kFloat64})
    for (int64_t C : {1, 3}) {
      SCOPED_TRACE(std::string(c10::toString(dtype)) + " C " + std::to_string(C));
      const auto [rendered, obs] = metric_case(dtype, C, 11 + C);
      const auto s = den::metric_sums(rendered, obs);
      const auto r = rendered.to(torch::kFloat64), t = obs.target.to(torch::kFloat64);
      const auto d2 = (r - t).pow(2);
      EXPECT_NEAR(s.sse, d2.sum().item<double>(), 1e-12 * d2.sum().item<double>());
      EXPECT_EQ(s.n_valid, obs.mask.sum().item<int64_t>());
      const auto per_image = d2.sum(torch::IntArrayRef{0, 2});
      const auto valid = obs.mask.sum(0);
      ASSERT_EQ(s.image_sse.size(), 9u);
      for (int64_t j = 0; j < 9; ++j) {
        EXPECT_NEAR(s.image_sse[j], per_image[j].item<double>(), 1e-12 * per_image[j].item<double>());
        EXPECT_EQ(s.image_valid[j], valid[j].item<int64_t>());
      }
      const auto lum_r = r.mean(-1), lum_i = t.mean(-1);
      const auto dark = obs.mask & (lum_r > 0.02) & (lum_i < 0.25 * lum_r);
      const double dark_sse = (d2.sum(-1) * dark.to(torch::kFloat64)).sum().item<double>();
      EXPECT_GT(dark.sum().item<int64_t>(), 100);  // the case has shadow-like observations to count
      EXPECT_EQ(s.n_dark, dark.sum().item<int64_t>());
      EXPECT_NEAR(s.dark_sse, dark_sse, 1e-12 * dark_sse);
      // the same to the last bit at one thread as at two
      at::set_num_threads(1);
      const auto one = den::metric_sums(rendered, obs);
      at::set_num_threads(2);
      EXPECT_EQ(one.sse, s.sse);
      EXPECT_EQ(one.dark_sse, s.dark_sse);
      EXPECT_EQ(one.image_sse, s.image_sse);
      EXPECT_EQ(one.n_dark, s.n_dark);
    }
}

TEST(MetricSums, RefuseARenderingOfAnotherShape) {
  const auto [rendered, obs] = metric_case(torch::kFloat32, 3, 5);
  EXPECT_THROW(den::metric_sums(rendered.narrow(1, 0, 8), obs), c10::Error);
  EXPECT_THROW(den::metric_sums(rendered.to(torch::kFloat64), obs), c10::Error);
}

}  // namespace
