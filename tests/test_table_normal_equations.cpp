// The table step's per-bin normal equations (modules/table_normal_equations.h) against rows formed from the
// reference basis evaluation (eval_bases of a unit table: the rows formed as tensors, without the kernel), and
// against the rendering they describe: x^T H x - 2 g^T x + I.I must be RP's squared error at B*'s own entries.
#include <gtest/gtest.h>

#include "test_support.h"

#include <den/brdf/microfacet.h>
#include <den/modules/layer_cases.h>
#include <den/modules/reprojection_loss.h>
#include <den/modules/table_normal_equations.h>

#include <ATen/Parallel.h>

#include <cmath>

using den::test::relative_gap;

namespace {


struct BinSums {
  torch::Tensor H, g;  // [n_s, C, 3 n_c, 3 n_c], [n_s, C, 3 n_c]
};

BinSums table_sums(const den::TabulatedSvbrdf& model, const den::PreparedObservations& obs, const torch::Tensor& z,
                   int64_t begin, int64_t end) {
  const int64_t n_s = model.basis().size(0) - 1, C = model.channels(), K3 = 3 * model.n_c();
  BinSums s{torch::zeros({n_s, C, K3, K3}, torch::kFloat64), torch::zeros({n_s, C, K3}, torch::kFloat64)};
  den::add_table_normal_equations(model, obs, z, begin, end, s.H, s.g);
  return s;
}

/// The rows a [valid observations, C, 3 n_c] and their bins, from eval_bases with D = 1 and k_d = 0 (S and F
/// held at the model's tables), then summed per bin by plain loops.
BinSums reference_sums(const den::TabulatedSvbrdf& model, const den::PreparedObservations& obs,
                       const torch::Tensor& z) {
  const int64_t n_s = model.basis().size(0) - 1, n_c = model.n_c(), C = model.channels(), K3 = 3 * n_c;
  auto unit = torch::zeros_like(model.basis());
  unit.narrow(0, 0, n_s).fill_(1.0);
  const auto G = den::eval_bases(unit, model, obs.terms, den::ShadowMode::Held);  // [n_p, m, n_c, C]
  const auto base = z.unsqueeze(1).unsqueeze(-1) * obs.radiance.unsqueeze(2);     // [n_p, m, n_c, C]
  const auto w = obs.terms.h.weight.unsqueeze(-1).unsqueeze(-1);
  auto a = torch::stack({base * G * (1 - w), base * G * w, base / M_PI}, -1);       // [n_p, m, n_c, C, 3]
  a = a.permute({0, 1, 3, 2, 4}).reshape({obs.n_p(), obs.m(), C, K3});
  BinSums s{torch::zeros({n_s, C, K3, K3}, torch::kFloat64), torch::zeros({n_s, C, K3}, torch::kFloat64)};
  for (int64_t x = 0; x < obs.n_p(); ++x)
    for (int64_t j = 0; j < obs.m(); ++j) {
      if (!obs.mask[x][j].item<bool>()) continue;
      const int64_t b = obs.terms.h.index[x][j].item<int64_t>();
      const auto row = a[x][j];  // [C, K3]
      s.H[b] += row.unsqueeze(2) * row.unsqueeze(1);
      s.g[b] += row * obs.target[x][j].unsqueeze(1);
    }
  return s;
}

}  // namespace

TEST(TableNormalEquations, MatchTheReferenceRowsSummedPerBinForEveryVariant) {
  const den::BrdfOptions variants[4] = {den::BrdfOptions().n_s(16).n_t(8), den::BrdfOptions().n_s(16).shadowing(false),
                                        den::BrdfOptions().n_s(16).n_t(8).fresnel(false),
                                        den::BrdfOptions().n_s(16).n_t(8).colocated(true)};
  const char* names[4] = {"default", "no shadowing", "no Fresnel", "co-located"};
  for (int v = 0; v < 4; ++v) {
    for (int64_t C : {1, 3}) {
      auto c = den::random_layer_case(150, 9, 3, C, variants[v], torch::kFloat64, 29 + C);
      c.obs.L = c.obs.L.expand_as(c.obs.I).clone();
      c.obs.L.narrow(1, 2, 1).zero_();  // valid, unlit: no row
      const auto obs = den::prepare(c.obs, c.brdf, c.name);
      ASSERT_GT((~obs.mask).sum().item<int64_t>(), 0) << "the case has no masked observation";
      const den::TabulatedSvbrdf model(c.B, c.f0, c.brdf, c.name);
      const std::string what = std::string(names[v]) + ", C " + std::to_string(C);
      const auto ref = reference_sums(model, obs, c.z);
      ASSERT_GT(ref.H.abs().sum().item<double>(), 0) << what;
      // In one call, and in two calls over [0, 70) and [70, 150) adding to the same sums.
      const auto whole = table_sums(model, obs, c.z, 0, obs.n_p());
      auto parts = table_sums(model, obs, c.z, 0, 70);
      den::add_table_normal_equations(model, obs, c.z, 70, obs.n_p(), parts.H, parts.g);
      for (const BinSums* got : {&whole, static_cast<const BinSums*>(&parts)}) {
        EXPECT_LE(relative_gap(got->H, ref.H), 1e-12) << what << ": H";
        EXPECT_LE(relative_gap(got->g, ref.g), 1e-12) << what << ": g";
      }
      EXPECT_EQ((whole.H - whole.H.transpose(2, 3)).abs().max().item<double>(), 0.0) << what << ": H symmetric";
    }
  }
}

TEST(TableNormalEquations, DescribeRpsSquaredErrorAtTheTablesOwnEntries) {
  // ||a . x - I||^2 summed over the valid observations, x the entries each bin's rows read from B*, must be the
  // squared error of RP's rendering (a kernel of its own, reprojection_squared_error).
  for (int64_t C : {1, 3}) {
    const auto c = den::random_layer_case(120, 7, 3, C, den::BrdfOptions().n_s(16).n_t(8), torch::kFloat64, 5 + C);
    const auto obs = den::prepare(c.obs, c.brdf, c.name);
    const den::TabulatedSvbrdf model(c.B, c.f0, c.brdf, c.name);
    const auto s = table_sums(model, obs, c.z, 0, obs.n_p());
    const int64_t n_s = c.B.size(0) - 1, n_c = c.B.size(1);
    double quadratic = 0;
    for (int64_t b = 0; b < n_s; ++b)
      for (int64_t col = 0; col < C; ++col) {
        auto x = torch::empty({3 * n_c}, torch::kFloat64);
        for (int64_t k = 0; k < n_c; ++k) {
          x[3 * k + 0] = c.B[b][k][col];
          x[3 * k + 1] = c.B[std::min(b + 1, n_s - 1)][k][col];
          x[3 * k + 2] = c.B[n_s][k][col];
        }
        quadratic += (x.dot(s.H[b][col].mv(x)) - 2 * x.dot(s.g[b][col])).item<double>();
      }
    const double ii = (obs.target * obs.target * obs.mask.unsqueeze(-1)).sum().item<double>();
    const double sse = den::reprojection_squared_error(c.z, model, obs).sse.item<double>();
    ASSERT_GT(sse, 0);
    EXPECT_NEAR(quadratic + ii, sse, 1e-9 * ii) << "C " << C;
  }
}

TEST(TableNormalEquations, AreTheSameAtOneAndTwoThreads) {
  const auto c = den::random_layer_case(3000, 8, 3, 3, den::BrdfOptions().n_s(16).n_t(8), torch::kFloat64, 41);
  const auto obs = den::prepare(c.obs, c.brdf, c.name);
  const den::TabulatedSvbrdf model(c.B, c.f0, c.brdf, c.name);
  const int threads = at::get_num_threads();
  at::set_num_threads(1);
  const auto one = table_sums(model, obs, c.z, 0, obs.n_p());
  at::set_num_threads(2);
  const auto two = table_sums(model, obs, c.z, 0, obs.n_p());
  at::set_num_threads(threads);
  EXPECT_TRUE(torch::equal(one.H, two.H));
  EXPECT_TRUE(torch::equal(one.g, two.g));
}

TEST(TableNormalEquations, RefuseSumsOfAnotherShapeAndPointsOutOfRange) {
  const auto c = den::random_layer_case(10, 4, 2, 3, den::BrdfOptions().n_s(16).n_t(8), torch::kFloat64, 3);
  const auto obs = den::prepare(c.obs, c.brdf, c.name);
  const den::TabulatedSvbrdf model(c.B, c.f0, c.brdf, c.name);
  auto H = torch::zeros({16, 3, 6, 6}, torch::kFloat64), g = torch::zeros({16, 3, 6}, torch::kFloat64);
  auto expect_refused = [&](torch::Tensor h, torch::Tensor gg, const torch::Tensor& z, int64_t b, int64_t e,
                            const std::string& part) {
    try {
      den::add_table_normal_equations(model, obs, z, b, e, h, gg);
      ADD_FAILURE() << "expected a refusal naming " << part;
    } catch (const c10::Error& err) {
      EXPECT_NE(std::string(err.what_without_backtrace()).find(part), std::string::npos) << err.what_without_backtrace();
    }
  };
  expect_refused(torch::zeros({16, 3, 6, 5}, torch::kFloat64), g, c.z, 0, 10, "Hb must be");
  expect_refused(H, torch::zeros({16, 3, 6}, torch::kFloat32), c.z, 0, 10, "gb must be");
  expect_refused(H, g, c.z.narrow(0, 0, 9), 0, 10, "z");
  expect_refused(H, g, c.z, 4, 11, "points [4, 11)");
  den::add_table_normal_equations(model, obs, c.z, 3, 3, H, g);  // an empty range adds nothing
  EXPECT_EQ(H.abs().sum().item<double>(), 0.0);
}

TEST(TableNormalEquations, ObservationsOfAnotherDtypeGiveTheSumsOfTheirConversion) {
  // float32 observations under a float64 model: only the range is converted, with the same sums as converting
  // all of them first.
  const auto c = den::random_layer_case(300, 6, 3, 3, den::BrdfOptions().n_s(16).n_t(8), torch::kFloat64, 13);
  const auto obs32 = den::prepare(c.obs, c.brdf, c.name).to(torch::kFloat32);
  const den::TabulatedSvbrdf model(c.B, c.f0, c.brdf, c.name);
  auto ranged = table_sums(model, obs32, c.z, 100, 250);
  const auto rows = torch::arange(100, 250, torch::kInt64);
  const auto converted = table_sums(model, obs32.to(torch::kFloat64).select(rows), c.z.index_select(0, rows), 0, 150);
  ASSERT_GT(converted.H.abs().sum().item<double>(), 0);
  EXPECT_TRUE(torch::equal(ranged.H, converted.H));
  EXPECT_TRUE(torch::equal(ranged.g, converted.g));
}
