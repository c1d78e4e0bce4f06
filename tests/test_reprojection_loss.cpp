// RP fused with Eq. 10's squared error (modules/reprojection_loss.h) against RP's rendering scored by
// squared_error: the same sum, count and gradients, for every layer case and model variant (float64).
#include <gtest/gtest.h>

#include "test_support.h"

#include <den/modules/layer_cases.h>
#include <den/modules/reprojection_function.h>
#include <den/modules/reprojection_loss.h>

using den::test::relative_gap;

namespace {
struct ErrorAndGrads {
  double sse = 0;
  int64_t n_values = 0;
  torch::Tensor dz, dB;
};

/// The error of rendering c.z under c.B, and its gradients, by `error` (fused or not).
template <typename Error>
ErrorAndGrads error_and_grads(const den::LayerCase& c, const den::PreparedObservations& obs, const Error& error) {
  auto z = c.z.to(torch::kFloat64).clone().requires_grad_(true);
  auto B = c.B.to(torch::kFloat64).clone().requires_grad_(true);
  const den::TabulatedSvbrdf model(B, c.f0.to(torch::kFloat64), c.brdf, c.name);
  const den::SquaredError e = error(z, model);
  e.sse.backward();
  return {e.sse.item<double>(), e.n_values, z.grad(), B.grad()};
}


std::vector<den::LayerCase> loss_cases() {
  std::vector<den::LayerCase> cases;
  for (const auto& brdf : {den::BrdfOptions().n_s(16).n_t(8), den::BrdfOptions().n_s(16).shadowing(false),
                           den::BrdfOptions().n_s(16).n_t(8).colocated(true)})
    for (int64_t C : {1, 3}) cases.push_back(den::random_layer_case(29, 9, 4, C, brdf, torch::kFloat64, 3 + C));
  auto extremes = den::extreme_layer_cases(torch::kFloat64, 7);
  cases.insert(cases.end(), extremes.begin(), extremes.end());
  return cases;
}
}  // namespace

TEST(ReProjectionLoss, MatchesRenderingThenSquaredErrorWithItsGradients) {
  for (auto c : loss_cases()) {
    // Valid observations with no light (L = 0): rendered 0 against a non-zero pixel, an error with no gradient.
    c.obs.L = c.obs.L.expand_as(c.obs.I).clone();
    c.obs.L.narrow(1, 0, 1).zero_();
    const auto obs = den::prepare(c.obs, c.brdf, c.name);
    auto gen = at::detail::createCPUGenerator(21);
    const auto scored = torch::rand({obs.n_p(), obs.m()}, gen, torch::dtype(torch::kFloat64)) < 0.6;
    for (const auto& s : {torch::Tensor(), scored}) {
      const std::string what = c.name + (s.defined() ? ", scored subset" : ", all valid");
      const auto fused = error_and_grads(c, obs, [&](const torch::Tensor& z, const den::TabulatedSvbrdf& m) {
        return den::reprojection_squared_error(z, m, obs, s);
      });
      const auto plain = error_and_grads(c, obs, [&](const torch::Tensor& z, const den::TabulatedSvbrdf& m) {
        return den::squared_error(den::reprojection(z, m, obs), obs, s);
      });
      EXPECT_EQ(fused.n_values, plain.n_values) << what;
      EXPECT_NEAR(fused.sse, plain.sse, 1e-12 * std::max(1.0, plain.sse)) << what;
      EXPECT_LE(relative_gap(fused.dz, plain.dz), 1e-11) << what << ": dz";
      EXPECT_LE(relative_gap(fused.dB, plain.dB), 1e-11) << what << ": dB";
    }
  }
}

TEST(ReProjectionLoss, UnlitValidObservationsCountTheirPixelsWithoutGradient) {
  auto c = den::random_layer_case(6, 5, 3, 3, den::BrdfOptions().n_s(16).n_t(8), torch::kFloat64, 5);
  c.obs.M.fill_(true);
  c.obs.L = torch::zeros_like(c.obs.I);  // every observation valid and unlit: I^ = 0
  const auto obs = den::prepare(c.obs, c.brdf, c.name);
  auto z = c.z.clone().requires_grad_(true);
  const den::TabulatedSvbrdf model(c.B.clone().requires_grad_(true), c.f0, c.brdf, c.name);
  const auto e = den::reprojection_squared_error(z, model, obs);
  EXPECT_EQ(e.n_values, 6 * 5 * 3);
  EXPECT_NEAR(e.sse.item<double>(), c.obs.I.pow(2).sum().item<double>(), 1e-12);
  e.sse.backward();
  EXPECT_EQ(z.grad().abs().max().item<double>(), 0.0);
  EXPECT_EQ(model.basis().grad().abs().max().item<double>(), 0.0);
}

namespace {
/// What the fused pass formed for `e` in its forward: the gradients its autograd node keeps for z and B
/// (undefined when the pass was told not to form them).
std::pair<torch::Tensor, torch::Tensor> formed_gradients(const den::SquaredError& e) {
  auto node = std::dynamic_pointer_cast<torch::autograd::CppNode<den::ReProjectionLossFunction>>(e.sse.grad_fn());
  EXPECT_TRUE(node) << "the loss comes from ReProjectionLossFunction";
  if (!node) return {};
  auto saved = [&](const char* name) {
    const auto& v = node->ctx_.saved_data[name];
    return v.isTensor() ? v.toTensor() : torch::Tensor();
  };
  return {saved("dz"), saved("dB")};
}
}  // namespace

TEST(ReProjectionLoss, OnlyTheGradientsAskedForAreFormed) {
  const auto c = den::random_layer_case(12, 7, 3, 3, den::BrdfOptions().n_s(16).n_t(8), torch::kFloat64, 8);
  const auto obs = den::prepare(c.obs, c.brdf, c.name);
  for (const bool z_trained : {true, false}) {
    // z and B each trained or constant (both constant needs no node): the pass forms only what is trained.
    auto z = z_trained ? c.z.clone().requires_grad_(true) : c.z.clone();
    auto B = z_trained ? c.B.clone() : c.B.clone().requires_grad_(true);
    const den::TabulatedSvbrdf model(B, c.f0, c.brdf, c.name);
    const auto e = den::reprojection_squared_error(z, model, obs);
    const auto [dz, dB] = formed_gradients(e);
    EXPECT_EQ(dz.defined(), z_trained) << "dz formed with z trained: " << z_trained;
    EXPECT_EQ(dB.defined(), !z_trained) << "dB formed with B trained: " << !z_trained;
    e.sse.backward();
    const auto& trained = z_trained ? z : model.basis();
    ASSERT_TRUE(trained.grad().defined());
    EXPECT_GT(trained.grad().abs().max().item<double>(), 0.0);
  }
  const den::TabulatedSvbrdf model(c.B.clone(), c.f0, c.brdf, c.name);
  const auto z = c.z.clone().requires_grad_(true);
  const auto trained_sse = den::reprojection_squared_error(z, model, obs).sse;
  torch::NoGradGuard no_grad;  // an evaluation: the same sum, and nothing for autograd
  const auto evaluated = den::reprojection_squared_error(z, model, obs).sse;
  EXPECT_FALSE(evaluated.requires_grad());
  EXPECT_NEAR(evaluated.item<double>(), trained_sse.item<double>(), 1e-12);
}
