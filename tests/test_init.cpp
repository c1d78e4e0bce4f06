// Initialisation (paper Sec. 4.3): k-means++ and the initial tables.
#include <gtest/gtest.h>

#include <den/data/synthetic.h>
#include <den/train/init.h>

#include <algorithm>
#include <string>
#include <vector>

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

TEST(InitKmeans, MoreClustersThanDistinctValuesGivesEachValueItsOwnCluster) {
  // 4 distinct values (each twice), 6 clusters. Equal points are equally far from every centre, so they share a
  // label and at most 4 clusters can have members: "none empty" cannot hold here. What must hold: every distinct
  // value gets a cluster of its own, centred on it, and the 2 spare clusters keep finite centres on the data
  // (re-seeded, not NaN from an empty mean), over several seeds.
  const std::vector<double> values = {0.0, 1.0, 2.0, 3.0};
  auto x = torch::tensor({0.0, 0.0, 1.0, 1.0, 2.0, 2.0, 3.0, 3.0}, torch::kFloat64).view({8, 1});
  for (uint64_t seed = 0; seed < 10; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    auto gen = at::detail::createCPUGenerator(seed);
    auto [labels, centres] = den::kmeans(x, 6, 20, gen);
    ASSERT_EQ(labels.numel(), 8);
    ASSERT_EQ(centres.size(0), 6);
    EXPECT_TRUE(torch::isfinite(centres).all().item<bool>());
    auto counts = torch::bincount(labels, {}, 6);
    EXPECT_EQ((counts > 0).sum().item<int64_t>(), 4) << "counts " << counts;
    std::vector<int64_t> seen;
    for (int64_t v = 0; v < 4; ++v) {
      const int64_t a = labels[2 * v].item<int64_t>(), b = labels[2 * v + 1].item<int64_t>();
      EXPECT_EQ(a, b) << "equal points, different clusters";
      EXPECT_EQ(std::count(seen.begin(), seen.end(), a), 0) << "value " << values[v] << " shares a cluster";
      seen.push_back(a);
      EXPECT_EQ(centres[a][0].item<double>(), values[v]) << "a cluster's centre is its members' value";
    }
    for (int64_t c = 0; c < 6; ++c) {
      const double v = centres[c][0].item<double>();
      EXPECT_EQ(std::count(values.begin(), values.end(), v), 1) << "centre " << c << " = " << v << " is off the data";
    }
  }
}

TEST(InitKmeans, EnoughDistinctValuesLeavesNoClusterEmpty) {
  // Where it is possible (at least k distinct values), every cluster has a member at the end, also with
  // duplicated points and a cluster count close to the number of distinct points, over many seeds.
  for (uint64_t seed = 0; seed < 40; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    auto data_gen = at::detail::createCPUGenerator(1000 + seed);
    auto distinct = torch::rand({8, 3}, data_gen, torch::dtype(torch::kFloat64));
    // 8 distinct points, 6 of them duplicated: 14 points, k = 7.
    auto x = torch::cat({distinct, distinct.narrow(0, 0, 6)});
    auto gen = at::detail::createCPUGenerator(seed);
    auto [labels, centres] = den::kmeans(x, 7, 30, gen);
    auto counts = torch::bincount(labels, {}, 7);
    EXPECT_GT(counts.min().item<int64_t>(), 0) << "counts " << counts;
    EXPECT_TRUE(torch::isfinite(centres).all().item<bool>());
  }
}

TEST(InitBasis, KMeansStartIsCloseToTheTruth) {
  // Shiny materials: the minimum-filter idea (a point's darkest observations are diffuse) holds for them; the
  // default set's rough lobe (alpha 0.5, k_s 12) lifts every observation and biases the estimate up by ~0.2.
  using Ndf = den::AnalyticLobe::Ndf;
  std::vector<den::SynthMaterial> mats = {den::synthetic_material(Ndf::Beckmann, 0.12, 3.0, {{0.6, 0.1, 0.1}}),
                                          den::synthetic_material(Ndf::GGX, 0.15, 3.0, {{0.1, 0.5, 0.15}}),
                                          den::synthetic_material(Ndf::Beckmann, 0.2, 3.0, {{0.2, 0.3, 0.7}})};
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
