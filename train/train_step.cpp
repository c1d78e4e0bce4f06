#include <den/train/train_step.h>

#include <den/train/adam_step.h>
#include <den/util/checks.h>
#include <den/util/random_mask.h>

#include <ATen/Parallel.h>

#include <algorithm>
#include <cstring>
#include <type_traits>

namespace den {
namespace {
/// The bits of `w` where `hide` is false, +0 where it is true: the select as an AND with an all-ones or all-zeros
/// mask, with no branch (a branch on the hold-out's random half would mispredict every other entry).
template <typename scalar_t>
inline scalar_t zero_if(scalar_t w, bool hide) {
  using bits_t = std::conditional_t<sizeof(scalar_t) == 4, uint32_t, uint64_t>;  // as wide as the value
  static_assert(sizeof(scalar_t) == sizeof(bits_t), "float or double");
  bits_t b;
  std::memcpy(&b, &w, sizeof b);
  b &= static_cast<bits_t>(hide) - bits_t(1);  // hide: 0; else all ones
  std::memcpy(&w, &b, sizeof b);
  return w;
}

/// weight where `hidden` is false, 0 where it is true: weight.masked_fill(hidden, 0) to the bit, in one parallel
/// loop (faster than ATen's masked_fill on the trainer's batches).
torch::Tensor zero_where_hidden(const torch::Tensor& weight, const torch::Tensor& hidden) {
  if (!weight.is_contiguous() || !hidden.is_contiguous() || hidden.scalar_type() != torch::kBool ||
      (weight.scalar_type() != torch::kFloat && weight.scalar_type() != torch::kDouble))
    return weight.masked_fill(hidden, 0.0);
  auto out = torch::empty_like(weight);
  AT_DISPATCH_FLOATING_TYPES(weight.scalar_type(), "zero_where_hidden", [&] {
    const scalar_t* w = weight.data_ptr<scalar_t>();
    const bool* h = hidden.data_ptr<bool>();
    scalar_t* o = out.data_ptr<scalar_t>();
    at::parallel_for(0, weight.numel(), 1 << 14, [&](int64_t begin, int64_t end) {
      for (int64_t i = begin; i < end; ++i) o[i] = zero_if(w[i], h[i]);
    });
  });
  return out;
}
}  // namespace

HeldOutLights hold_out_lights(const PreparedObservations& batch, const torch::Tensor& hidden) {
  check_shape(hidden, "hidden", {batch.n_p(), batch.m()}, "bool [n_p, m] like the batch");
  HeldOutLights h;
  h.hidden = hidden;
  h.seen = batch;
  h.seen.dm_weight = zero_where_hidden(batch.dm_weight, hidden);
  return h;
}

HeldOutLights hold_out_lights(const PreparedObservations& batch, double fraction, at::Generator& gen) {
  return hold_out_lights(batch, random_mask(batch.n_p(), batch.m(), fraction, gen));
}

double basis_learning_rate(const Den& model, const TrainerOptions& options) {
  return options.lr_basis() * std::max(1e-6, model->svbrdf().ndf().detach().mean().item<double>());
}

std::unique_ptr<torch::optim::Adam> make_optimiser(Den& model, const TrainerOptions& options, double basis_lr) {
  std::vector<torch::optim::OptimizerParamGroup> groups;
  groups.emplace_back(model->encoder->parameters(), std::make_unique<torch::optim::AdamOptions>(options.lr()));
  groups.emplace_back(std::vector<torch::Tensor>{model->rp->B}, std::make_unique<torch::optim::AdamOptions>(basis_lr));
  return std::make_unique<torch::optim::Adam>(groups, torch::optim::AdamOptions(options.lr()));
}

namespace {
void mark_part(const StepParts& parts, const char* part) {
  if (parts) parts(part);
}
}  // namespace

SquaredError batch_error(Den& model, const PreparedObservations& seen, const PreparedObservations& batch,
                         const torch::Tensor& scored, const StepParts& parts) {
  // The trainable-DM variant reads RP's parameter, so DM's backward adds to its gradient.
  const auto d = model->options.trainable_dm() ? model->dm->forward(seen, model->rp->B) : model->dm->forward(seen);
  mark_part(parts, "dm_forward");
  const auto z = model->encoder->forward(d);
  mark_part(parts, "encoder_forward");
  auto error = model->rp->squared_error(z, batch, scored);  // RP fused with the loss: Eq. 11's gradients formed
  mark_part(parts, "rp_loss_forward");
  return error;
}

/// lambda * mean((second difference of D along u)^2) / mean(D^2) (TrainerOptions::smoothness).
torch::Tensor smoothness_prior(Den& model, double weight) {
  const int64_t n_s = model->svbrdf().n_s();
  auto D = model->rp->B.narrow(0, 0, n_s);
  auto d2 = D.narrow(0, 2, n_s - 2) - 2 * D.narrow(0, 1, n_s - 2) + D.narrow(0, 0, n_s - 2);
  return weight * d2.pow(2).mean() / D.detach().pow(2).mean().clamp_min(1e-12);
}

void optimiser_update(Den& model, torch::optim::Adam& optimiser, const StepParts& parts) {
  adam_step(optimiser);
  mark_part(parts, "adam");
  model->project();  // D >= 0, k_d >= 0, and DM's copy of B* refreshed
  mark_part(parts, "project");
}

SquaredError train_step(Den& model, torch::optim::Adam& optimiser, const PreparedObservations& batch,
                        const TrainerOptions& options, at::Generator& gen, const StepParts& parts) {
  SquaredError error;
  if (batch.n_values() == 0) return error;  // nothing to fit in an all-masked batch
  if (options.light_holdout() > 0) {
    // z must predict the observations hidden from DM from the others.
    const auto h = hold_out_lights(batch, options.light_holdout(), gen);
    mark_part(parts, "hold_out");
    error = batch_error(model, h.seen, batch, h.hidden, parts);
  } else {
    error = batch_error(model, batch, batch, torch::Tensor(), parts);
  }
  if (error.n_values == 0) return error;
  auto loss = error.mse();
  auto objective = options.smoothness() > 0 ? loss + smoothness_prior(model, options.smoothness()) : loss;
  optimiser.zero_grad();
  objective.backward();
  mark_part(parts, "backward");
  optimiser_update(model, optimiser, parts);
  error.sse = loss.detach();  // from here on: the batch's MSE, as logged
  return error;
}

}  // namespace den
