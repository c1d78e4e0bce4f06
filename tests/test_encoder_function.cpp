// The encoder's layers as one autograd Function over blocks of rows (modules/encoder_function.h): the same
// forward and gradients as autograd through Linear and tanh, checked by finite differences in float64, the same
// bits at any thread count, gradients skipped where none is asked for, and bad shapes refused by name.
#include "test_support.h"

#include <den/modules/encoder.h>
#include <den/modules/encoder_function.h>
#include <den/util/finite_difference.h>

namespace {

/// The layers by hand, through autograd: linear, tanh, ..., linear.
torch::Tensor reference_layers(const torch::Tensor& x, const std::vector<torch::Tensor>& p) {
  auto a = x;
  for (size_t k = 0; k < p.size(); k += 2) {
    a = torch::nn::functional::linear(a, p[k], p[k + 1]);
    if (k + 2 < p.size()) a = torch::tanh(a);
  }
  return a;
}

den::Encoder encoder(int64_t n_c, torch::ScalarType dtype, uint64_t seed = 5) {
  torch::manual_seed(seed);
  den::Encoder e{den::EncoderOptions(n_c)};
  e->to(dtype);
  for (auto& p : e->parameters()) {  // biases away from their zero start, so their gradients are exercised too
    torch::NoGradGuard no_grad;
    p.add_(0.1 * torch::randn_like(p));
  }
  return e;
}

/// Gradients of sum(y * r) for x and every parameter.
std::vector<torch::Tensor> gradients(const torch::Tensor& y, const torch::Tensor& r, const torch::Tensor& x,
                                     const std::vector<torch::Tensor>& p) {
  std::vector<torch::Tensor> inputs{x};
  inputs.insert(inputs.end(), p.begin(), p.end());
  return torch::autograd::grad({(y * r).sum()}, inputs);
}

}  // namespace

TEST(EncoderLayers, ForwardAndGradientsMatchAutogradThroughLinearAndTanh) {
  at::set_num_threads(2);
  // Row counts of one block, of two, of three and of one row; n_c of the default and of a small model.
  for (const int64_t n_c : {3, 9}) {
    auto e = encoder(n_c, torch::kFloat64);
    const auto p = e->layer_params();
    for (const int64_t n : {1, 100, 128, 1025}) {
      SCOPED_TRACE("n_c " + std::to_string(n_c) + ", " + std::to_string(n) + " rows");
      const auto x = torch::randn({n, n_c}, torch::kFloat64).requires_grad_(true);
      const auto r = torch::randn({n, n_c}, torch::kFloat64);
      const auto y = den::encoder_layers(x, p);
      const auto y_ref = reference_layers(x, p);
      ASSERT_EQ(y.sizes(), y_ref.sizes());
      EXPECT_LT(den::test::relative_gap(y, y_ref), 1e-13);
      const auto g = gradients(y, r, x, p), g_ref = gradients(y_ref, r, x, p);
      ASSERT_EQ(g.size(), g_ref.size());
      for (size_t k = 0; k < g.size(); ++k) {
        ASSERT_TRUE(g[k].defined()) << "gradient " << k;
        EXPECT_LT(den::test::relative_gap(g[k], g_ref[k]), 1e-12) << "gradient " << k << " (0: x, then W_0, b_0, ...)";
      }
      // The module's forward is the softmax of these layers of its log-centred input.
      const auto d = torch::rand({n, n_c}, torch::kFloat64) + 0.1;
      const auto l = torch::log(d);
      const auto z_ref = torch::softmax(reference_layers(l - l.mean(1, true), p), 1);
      EXPECT_LT(den::test::relative_gap(e->forward(d), z_ref), 1e-13);
    }
  }
}

TEST(EncoderLayers, GradientsMatchCentralDifferences) {
  at::set_num_threads(2);
  const int64_t n_c = 2, n = 130;  // two blocks of 65 rows
  ASSERT_EQ(den::encoder_block_rows(n), 65);
  auto e = encoder(n_c, torch::kFloat64);
  auto p = e->layer_params();
  auto x = torch::randn({n, n_c}, torch::kFloat64).requires_grad_(true);
  const auto r = torch::randn({n, n_c}, torch::kFloat64);
  const auto g = gradients(den::encoder_layers(x, p), r, x, p);
  std::vector<torch::Tensor> leaves{x};
  leaves.insert(leaves.end(), p.begin(), p.end());
  for (size_t k = 0; k < leaves.size(); ++k) {
    auto t = leaves[k].detach();  // shares storage: perturbed in place by central_difference
    const auto fd = den::central_difference(
        [&] {
          torch::NoGradGuard no_grad;
          return (den::encoder_layers(x.detach(), p) * r).sum().item<double>();
        },
        t, 1e-6);
    EXPECT_LT(den::max_relative_error(g[k], fd), 1e-6) << "gradient " << k << " (0: x, then W_0, b_0, ...)";
  }
}

TEST(EncoderLayers, OneThreadAndTwoGiveTheSameBits) {
  auto e = encoder(9, torch::kFloat32);
  const auto p = e->layer_params();
  const auto x = torch::randn({1024, 9}).requires_grad_(true);
  const auto r = torch::randn({1024, 9});
  auto run = [&](int threads) {
    at::set_num_threads(threads);
    const auto y = den::encoder_layers(x, p);
    auto g = gradients(y, r, x, p);
    g.insert(g.begin(), y.detach());
    return g;
  };
  const auto one = run(1), two = run(2);
  at::set_num_threads(2);
  ASSERT_EQ(one.size(), two.size());
  for (size_t k = 0; k < one.size(); ++k) EXPECT_TRUE(torch::equal(one[k], two[k])) << "output " << k;
}

TEST(EncoderLayers, WithXAndTheFirstLayerFrozenTheOtherLayersGetAutogradsGradients) {
  at::set_num_threads(2);
  auto e = encoder(3, torch::kFloat64);
  auto p = e->layer_params();
  // x constant and the first layer frozen: the backward stops above them (needs_input_grad), and every other
  // layer's gradients are still autograd's.
  std::vector<torch::Tensor> q = p;
  q[0] = p[0].detach();
  q[1] = p[1].detach();
  const auto x = torch::randn({300, 3}, torch::kFloat64);
  const auto r = torch::randn({300, 3}, torch::kFloat64);
  const auto y = den::encoder_layers(x, q);
  const auto y_ref = reference_layers(x, q);
  std::vector<torch::Tensor> trained(q.begin() + 2, q.end());
  const auto g_ref = torch::autograd::grad({(y_ref * r).sum()}, trained);
  // The Function's own backward, asked directly: no gradient for x, W_0 or b_0 (slots 0-2), one for each other
  // layer's tensors.
  auto node = std::dynamic_pointer_cast<torch::autograd::CppNode<den::EncoderLayersFunction>>(y.grad_fn());
  ASSERT_TRUE(node) << "y comes from EncoderLayersFunction";
  const auto slots = den::EncoderLayersFunction::backward(&node->ctx_, {r});
  ASSERT_EQ(slots.size(), 1 + q.size());
  for (size_t i = 0; i < slots.size(); ++i) EXPECT_EQ(slots[i].defined(), i >= 3) << "gradient slot " << i;
  (y * r).sum().backward();
  for (size_t k = 0; k < trained.size(); ++k) {
    ASSERT_TRUE(trained[k].grad().defined()) << k;
    EXPECT_LT(den::test::relative_gap(trained[k].grad(), g_ref[k]), 1e-12) << k;
  }
  // Without any gradient wanted, the forward alone (no Function): the same values.
  torch::NoGradGuard no_grad;
  const auto y0 = den::encoder_layers(x, p);
  EXPECT_LT(den::test::relative_gap(y0, reference_layers(x, p)), 1e-13);
}

TEST(EncoderLayers, RowBlocksFollowTheRowCountAlone) {
  // One block below 128 rows; then max(2, ceil(n / 512)) blocks of equal length but the last.
  EXPECT_EQ(den::encoder_block_rows(0), 1);
  EXPECT_EQ(den::encoder_block_rows(127), 127);
  EXPECT_EQ(den::encoder_block_rows(128), 64);
  EXPECT_EQ(den::encoder_block_rows(1024), 512);
  EXPECT_EQ(den::encoder_block_rows(1025), 342);
  EXPECT_EQ(den::encoder_block_rows(57721), 511);  // 113 blocks
  // An empty batch: an empty output and zero gradients.
  auto e = encoder(3, torch::kFloat64);
  const auto p = e->layer_params();
  const auto x = torch::zeros({0, 3}, torch::kFloat64).requires_grad_(true);
  const auto y = den::encoder_layers(x, p);
  EXPECT_EQ(y.size(0), 0);
  const auto g = gradients(y, torch::zeros({0, 3}, torch::kFloat64), x, p);
  for (size_t k = 1; k < g.size(); ++k) EXPECT_EQ(g[k].abs().sum().item<double>(), 0.0) << k;
}

TEST(EncoderLayers, BadShapesAreRefusedByName) {
  auto e = encoder(3, torch::kFloat64);
  auto p = e->layer_params();
  const auto x = torch::randn({10, 3}, torch::kFloat64);
  den::test::expect_error_with([&] { den::encoder_layers(torch::randn({10, 4}, torch::kFloat64), p); },
                               {"W_0", "[6, 3]"});
  auto wrong = p;
  wrong[3] = torch::zeros({5}, torch::kFloat64);
  den::test::expect_error_with([&] { den::encoder_layers(x, wrong); }, {"b_1", "[n_{k+1}]"});
  wrong = p;
  wrong.pop_back();
  den::test::expect_error_with([&] { den::encoder_layers(x, wrong); }, {"params", "W_0, b_0"});
  den::test::expect_error_with([&] { den::encoder_layers(x.to(torch::kFloat32), p); }, {"x", "W_0"});
}
