// PreparedObservations::compacted: each point's valid observations first, unneeded columns dropped. What training
// reads for multi-view captures, so every per-point sum (the rendered error, DM's distances) must be unchanged.
#include "test_support.h"

#include <den/brdf/microfacet.h>
#include <den/brdf/ndf_table.h>
#include <den/data/geometry.h>
#include <den/model/tabulated_svbrdf.h>
#include <den/modules/distance_measure_function.h>
#include <den/train/trainer.h>

namespace {

TEST(Compaction, KeepsEveryPerPointSumAndDropsUnneededColumns) {
  torch::manual_seed(3);
  const int64_t n_p = 40, m = 12, n_c = 3;
  auto f64 = torch::kFloat64;
  auto n = torch::nn::functional::normalize(torch::randn({n_p, 1, 3}, f64) * 0.2 + torch::tensor({0.0, 0.0, 1.0}, f64),
                                            torch::nn::functional::NormalizeFuncOptions().dim(2));
  auto dirs = [&] {
    return torch::nn::functional::normalize(torch::randn({n_p, m, 3}, f64) * 0.5 + torch::tensor({0.0, 0.0, 1.0}, f64),
                                            torch::nn::functional::NormalizeFuncOptions().dim(2));
  };
  den::Observations obs;
  obs.P = den::cosines_from_directions(n, dirs(), dirs());
  obs.I = torch::rand({n_p, m, 3}, f64) * 0.5;
  obs.L = torch::full({n_p, m, 3}, 1.5, f64);
  obs.M = (torch::rand({n_p, m}, f64) < 0.35) & (obs.P.select(2, 0) > 0.01) & (obs.P.select(2, 1) > 0.01);
  obs.M[0] = obs.M[0] | (torch::arange(m) < 5);  // some point needs 5 or more columns
  const auto p = den::test::prepared(obs);
  const auto c = p.compacted();
  const int64_t most = p.mask.sum(1).max().item<int64_t>();
  EXPECT_EQ(c.m(), most);
  EXPECT_LT(c.m(), m);
  EXPECT_TRUE(torch::equal(c.mask.sum(1), p.mask.sum(1)));
  EXPECT_EQ(c.n_values(), p.n_values());

  auto B = torch::rand({91, n_c, 3}, f64);
  const den::TabulatedSvbrdf model(B, 0.04, p.terms.options);
  auto z = torch::softmax(torch::randn({n_p, n_c}, f64), 1);
  auto sse = [&](const den::PreparedObservations& q) {
    auto r = den::render(z, den::eval_bases(model, q.terms, den::ShadowMode::Held), q.radiance);
    return (r - q.target).pow(2).sum({1, 2});
  };
  EXPECT_LT((sse(c) - sse(p)).abs().max().item<double>(), 1e-12);
  auto d = den::distance_measure_layer(model, p), dc = den::distance_measure_layer(model, c);
  EXPECT_LT((d - dc).abs().max().item<double>(), 1e-12 * (1 + d.abs().max().item<double>()));
}

TEST(TrainingLayout, CompactsWhereItPaysAndLeavesOutOnlyTheCosines) {
  torch::manual_seed(5);
  const int64_t n_p = 30, m = 16;
  auto f64 = torch::kFloat64;
  auto unit = [&](double spread) {
    return torch::nn::functional::normalize(torch::randn({n_p, m, 3}, f64) * spread + torch::tensor({0.0, 0.0, 1.0}, f64),
                                            torch::nn::functional::NormalizeFuncOptions().dim(2));
  };
  den::Observations obs;
  obs.P = den::cosines_from_directions(unit(0.1), unit(0.5), unit(0.5));
  obs.I = torch::rand({n_p, m, 3}, f64);
  obs.L = torch::full({n_p, m, 3}, 1.0, f64);
  for (double valid : {1.0, 0.3}) {  // every observation valid (kept as is), and 30 % (compacted)
    SCOPED_TRACE("valid fraction " + std::to_string(valid));
    obs.M = (torch::rand({n_p, m}, f64) < valid) & (obs.P.select(2, 0) > 0.01);
    const auto p = den::test::prepared(obs);
    const auto t = den::training_layout(p);
    EXPECT_FALSE(t.cosines.defined());
    EXPECT_FALSE(t.terms.cos_h.defined());
    ASSERT_TRUE(p.cosines.defined());
    const auto expected = valid < 1 ? p.compacted() : p;
    EXPECT_EQ(t.m(), expected.m());
    if (valid < 1) EXPECT_LT(t.m(), m);
    for (const auto& [name, field] : den::observation_fields(expected)) {
      if (name == "cosines" || name == "cos_h") continue;
      const auto got = den::observation_fields(t);
      const auto it = std::find_if(got.begin(), got.end(), [&](const auto& f) { return f.first == name; });
      ASSERT_NE(it, got.end()) << name << " is missing from the training layout";
      EXPECT_TRUE(torch::equal(it->second, field)) << name;
    }
    // and the layout without cosines selects, converts and compacts like any other
    const auto rows = t.select(torch::tensor({0, 4, 7}));
    EXPECT_FALSE(rows.cosines.defined());
    EXPECT_TRUE(torch::equal(rows.target, t.target.index_select(0, torch::tensor({0, 4, 7}))));
    EXPECT_EQ(t.to(torch::kFloat32).dtype(), torch::kFloat32);
    EXPECT_EQ(t.select_images({0, 2}).m(), 2);
  }
}

}  // namespace
