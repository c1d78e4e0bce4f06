// The training step's light hold-out (train/trainer.h, hold_out_lights): RP renders only the observations the
// loss scores, and the loss and every gradient are those of rendering all of them.
#include <gtest/gtest.h>

#include <den/modules/den.h>
#include <den/modules/layer_cases.h>
#include <den/modules/loss.h>
#include <den/train/trainer.h>

namespace {
/// The loss and the gradients of every parameter after one backward.
std::pair<double, std::vector<torch::Tensor>> loss_and_grads(den::Den& model, const torch::Tensor& rendered,
                                                             const den::PreparedObservations& batch,
                                                             const torch::Tensor& hidden) {
  model->zero_grad();
  auto loss = den::squared_error(rendered, batch, hidden).mse();
  loss.backward();
  std::vector<torch::Tensor> grads;
  for (const auto& p : model->parameters())
    if (p.grad().defined()) grads.push_back(p.grad().clone());
  return {loss.item<double>(), grads};
}
}  // namespace

TEST(HeldOutLights, RenderingOnlyTheScoredObservationsLeavesTheLossAndGradientsUnchanged) {
  const auto c = den::random_layer_case(64, 12, 3, 3, den::BrdfOptions(), torch::kFloat32, 5);
  const auto batch = den::prepare(c.obs, c.brdf, "held-out case");
  torch::manual_seed(0);
  den::Den model(den::DenOptions(3, 3).brdf(c.brdf));
  model->set_basis(c.B.to(torch::kFloat32));
  auto gen = at::detail::createCPUGenerator(9);
  const auto h = den::hold_out_lights(batch, 0.5, gen);

  const auto hidden = h.hidden.unsqueeze(-1).expand_as(batch.radiance);
  const auto lit = batch.radiance != 0;
  ASSERT_GT((hidden & lit).sum().item<int64_t>(), 0) << "no hidden observation to score";
  ASSERT_GT((~hidden & lit).sum().item<int64_t>(), 0) << "no seen observation to leave out";
  EXPECT_TRUE(torch::equal(h.scored.radiance.masked_select(hidden), batch.radiance.masked_select(hidden)));
  EXPECT_EQ(h.scored.radiance.masked_select(~hidden).abs().max().item<float>(), 0.0f);
  EXPECT_TRUE(torch::equal(h.seen.dm_weight.masked_select(~h.hidden), batch.dm_weight.masked_select(~h.hidden)));
  EXPECT_EQ(h.seen.dm_weight.masked_select(h.hidden).abs().max().item<float>(), 0.0f);

  const auto all = model->forward(h.seen, batch).rendered;
  const auto [loss_all, grads_all] = loss_and_grads(model, all, batch, h.hidden);
  const auto scored = model->forward(h.seen, h.scored).rendered;
  const auto [loss_scored, grads_scored] = loss_and_grads(model, scored, batch, h.hidden);
  // RP rendered the seen observations in the first pass only.
  EXPECT_GT(all.masked_select(~hidden & lit).abs().max().item<float>(), 0.0f);
  EXPECT_EQ(scored.masked_select(~hidden).abs().max().item<float>(), 0.0f);
  EXPECT_TRUE(torch::equal(scored.masked_select(hidden), all.masked_select(hidden)));
  EXPECT_EQ(loss_scored, loss_all);
  ASSERT_EQ(grads_scored.size(), grads_all.size());
  ASSERT_GT(grads_all.size(), 0u);
  for (size_t k = 0; k < grads_all.size(); ++k)
    EXPECT_TRUE(torch::equal(grads_scored[k], grads_all[k])) << "parameter " << k;
}
