// The training step's light hold-out (train/trainer.h, hold_out_lights) and error (DenImpl::squared_error, RP
// fused with the loss): DM sees only the observations not hidden, and the step's loss and every gradient are
// those of rendering the batch and scoring the hidden observations.
#include <gtest/gtest.h>

#include <cmath>

#include <den/modules/den.h>
#include <den/modules/layer_cases.h>
#include <den/modules/loss.h>
#include <den/train/train_step.h>
#include <den/train/trainer.h>

namespace {
/// The loss and the gradients of every parameter after one backward.
std::pair<double, std::vector<torch::Tensor>> loss_and_grads(den::Den& model, const den::SquaredError& e) {
  auto loss = e.mse();
  loss.backward();
  std::vector<torch::Tensor> grads;
  for (const auto& p : model->parameters())
    if (p.grad().defined()) grads.push_back(p.grad().clone());
  model->zero_grad();
  return {loss.item<double>(), grads};
}

/// A float64 DEN over the case's bases (3 of them, RGB), its encoder seeded 0.
den::Den seeded_model(const den::LayerCase& c) {
  torch::manual_seed(0);
  den::Den model(den::TabulatedSvbrdf::neutral(3, 3, c.brdf));
  model->to(torch::kFloat64);
  model->set_basis(c.B);
  return model;
}
}  // namespace

TEST(HeldOutLights, TheStepsFusedErrorIsTheScoredErrorOfTheRendering) {
  const auto c = den::random_layer_case(64, 12, 3, 3, den::BrdfOptions(), torch::kFloat64, 5);
  const auto batch = den::prepare(c.obs, c.brdf, "held-out case");
  auto model = seeded_model(c);
  auto gen = at::detail::createCPUGenerator(9);
  const auto h = den::hold_out_lights(batch, 0.5, gen);

  ASSERT_GT((h.hidden & batch.mask).sum().item<int64_t>(), 0) << "no hidden observation to score";
  ASSERT_GT((~h.hidden & batch.mask).sum().item<int64_t>(), 0) << "no seen observation for DM";
  EXPECT_TRUE(torch::equal(h.seen.dm_weight.masked_select(~h.hidden), batch.dm_weight.masked_select(~h.hidden)));
  EXPECT_EQ(h.seen.dm_weight.masked_select(h.hidden).abs().max().item<double>(), 0.0);

  const auto [loss_plain, grads_plain] =
      loss_and_grads(model, den::squared_error(model->forward(h.seen, batch).rendered, batch, h.hidden));
  const auto [loss_fused, grads_fused] = loss_and_grads(model, model->squared_error(h.seen, batch, h.hidden));
  EXPECT_NEAR(loss_fused, loss_plain, 1e-14 * loss_plain);
  ASSERT_EQ(grads_fused.size(), grads_plain.size());
  ASSERT_EQ(grads_plain.size(), model->parameters().size());  // the encoder's layers and B*: all trained
  for (size_t k = 0; k < grads_plain.size(); ++k) {
    const double scale = grads_plain[k].abs().max().item<double>();
    EXPECT_GT(scale, 0.0) << "parameter " << k;
    EXPECT_LE((grads_fused[k] - grads_plain[k]).abs().max().item<double>(), 1e-10 * scale) << "parameter " << k;
  }
}

TEST(HeldOutLights, SeenWeightsAreMaskedFillToTheBit) {
  // Values whose bits a select by arithmetic would change: -0, a negative, infinities, NaN, a denormal.
  const auto c = den::random_layer_case(40, 12, 1, 3, den::BrdfOptions(), torch::kFloat64, 3);
  const auto prepared = den::prepare(c.obs, c.brdf, "masked-fill case");
  auto gen = at::detail::createCPUGenerator(4);
  const auto hidden = torch::rand({40, 12}, gen) < 0.5;
  for (auto dtype : {torch::kFloat32, torch::kFloat64}) {
    auto batch = prepared.to(dtype);
    auto w = torch::randn({40, 12}, gen).to(dtype);
    const double specials[] = {-0.0, -1.5, INFINITY, -INFINITY, NAN, 1e-310, 1e-40};
    for (int k = 0; k < 7; ++k) w.view(-1)[k * 13] = specials[k];
    batch.dm_weight = w;
    const auto seen = den::hold_out_lights(batch, hidden).seen.dm_weight;
    const auto expected = w.masked_fill(hidden, 0.0);
    const auto int_type = dtype == torch::kFloat32 ? torch::kInt32 : torch::kInt64;
    ASSERT_EQ(seen.scalar_type(), dtype);
    EXPECT_TRUE(torch::equal(seen.view(int_type), expected.view(int_type))) << dtype;
    EXPECT_GT((hidden & (w != 0)).sum().item<int64_t>(), 0);  // some non-zero weight was hidden
  }
}

TEST(HeldOutLights, TheStepHidesTheSetItsGeneratorDraws) {
  // train_step's loss is the fused error over the set hold_out_lights draws from the generator it is given: the
  // same seed gives that loss exactly, another seed another set and another loss.
  const auto c = den::random_layer_case(64, 12, 3, 3, den::BrdfOptions(), torch::kFloat64, 5);
  const auto batch = den::prepare(c.obs, c.brdf, "held-out case");
  auto loss_over = [&](uint64_t seed) {  // the loss over the set a generator seeded `seed` draws first
    auto model = seeded_model(c);
    auto gen = at::detail::createCPUGenerator(seed);
    const auto h = den::hold_out_lights(batch, 0.5, gen);
    torch::NoGradGuard no_grad;
    return model->squared_error(h.seen, batch, h.hidden).mse().item<double>();
  };
  auto model = seeded_model(c);
  const auto options = den::TrainerOptions().light_holdout(0.5);
  auto optimiser = den::make_optimiser(model, options, den::basis_learning_rate(model, options));
  auto gen = at::detail::createCPUGenerator(9);
  const double step_loss = den::train_step(model, *optimiser, batch, options, gen).sse.item<double>();
  EXPECT_NEAR(step_loss, loss_over(9), 1e-12 * step_loss);
  EXPECT_GT(std::abs(loss_over(10) - loss_over(9)), 1e-6 * step_loss) << "another seed hid the same set";
}
