// Initialisation (paper Sec. 4.3): k-means++ and the initial tables.
#include <gtest/gtest.h>

#include <den/data/synthetic.h>
#include <den/train/init.h>

TEST(InitKmeans, SeparatesClearClustersDeterministically) {
  auto gen = at::detail::createCPUGenerator(3);
  auto centres = torch::tensor({{0.1, 0.1, 0.1}, {0.8, 0.2, 0.1}, {0.2, 0.7, 0.9}}, torch::kFloat64);
  auto labels_true = torch::arange(300, torch::kInt64) % 3;
  auto x = centres.index_select(0, labels_true) + 0.01 * torch::randn({300, 3}, gen, torch::dtype(torch::kFloat64));
  auto g1 = at::detail::createCPUGenerator(11), g2 = at::detail::createCPUGenerator(11);
  auto a = den::kmeans(x, 3, 30, g1), b = den::kmeans(x, 3, 30, g2);
  EXPECT_TRUE(torch::equal(a.first, b.first));
  // Each found cluster is exactly one true cluster.
  for (int64_t c = 0; c < 3; ++c) {
    auto members = labels_true.masked_select(a.first == c);
    ASSERT_GT(members.numel(), 0);
    EXPECT_TRUE((members == members[0]).all().item<bool>());
  }
}

TEST(InitKmeans, MoreClustersThanDistinctPointsLeavesNoneEmpty) {
  // 4 distinct values, 6 clusters: empty clusters are re-seeded rather than left without data or NaN centres.
  auto x = torch::tensor({0.0, 0.0, 1.0, 1.0, 2.0, 2.0, 3.0, 3.0}, torch::kFloat64).view({8, 1});
  auto gen = at::detail::createCPUGenerator(0);
  auto r = den::kmeans(x, 6, 20, gen);
  EXPECT_TRUE(torch::isfinite(r.second).all().item<bool>());
  EXPECT_EQ(r.first.numel(), 8);
}

TEST(InitBasis, KMeansStartIsCloseToTheTruth) {
  // Shiny materials: the minimum-filter idea (a point's darkest observations are diffuse) holds for them; the
  // default set's rough lobe (alpha 0.5, k_s 12) lifts every observation and biases the estimate up by ~0.2.
  using Mat = den::SyntheticMaterial;
  std::vector<Mat> mats = {{Mat::Lobe::Beckmann, 0.12, 3.0, {{0.6, 0.1, 0.1}}},
                           {Mat::Lobe::GGX, 0.15, 3.0, {{0.1, 0.5, 0.15}}},
                           {Mat::Lobe::Beckmann, 0.2, 3.0, {{0.2, 0.3, 0.7}}}};
  auto cap = den::make_synthetic_capture(den::SyntheticOptions().n_c(3).materials(mats));
  auto prep = den::prepare(cap.obs, cap.brdf);
  auto init = den::initialise_basis(prep, 3, 0.04, den::InitOptions());
  const int64_t n_s = cap.brdf.n_s();
  EXPECT_TRUE(torch::isfinite(init.B).all().item<bool>());
  EXPECT_TRUE((init.B >= 0).all().item<bool>());
  // Every true albedo has an initial basis within 0.05 (the 10th percentile sits slightly above k_d / pi,
  // where the specular tail adds a little).
  auto kd_true = cap.B_true[n_s].to(torch::kFloat64), kd_init = init.B[n_s].to(torch::kFloat64);
  for (int64_t c = 0; c < 3; ++c) {
    auto d = (kd_init - kd_true[c]).abs().max(1);
    EXPECT_LE(std::get<0>(d).min().item<double>(), 0.05) << "true basis " << c;
  }
}
