#pragma once
// One training step of DEN (paper Sec. 4, docs/design.md 5), as fit() takes it and den bench epoch times it:
// the light hold-out drawn, DM and the encoder on what DM sees, RP's error fused with the loss, the backward
// pass, Adam, and the projection (D >= 0, k_d >= 0, DM's copy of B* refreshed). fit()'s optimiser is made here
// too, so that the bench steps the same way.
#include <den/train/trainer.h>

#include <functional>
#include <memory>

namespace den {

/// B*'s Adam rate of a run: TrainerOptions::lr_basis times the mean of the NDF entries of B* now (at least
/// 1e-6), fixed at the start of the run (a checkpoint keeps it: CheckpointMeta::basis_lr).
double basis_learning_rate(const Den& model, const TrainerOptions& options);

/// fit()'s optimiser: Adam over the encoder (rate options.lr()) and B* (rate `basis_lr`), in that order.
std::unique_ptr<torch::optim::Adam> make_optimiser(Den& model, const TrainerOptions& options, double basis_lr);

/// Told each part of a step as it ends: "hold_out", "dm_forward", "encoder_forward", "rp_loss_forward",
/// "backward", "adam", "project" (den bench epoch's clock; "hold_out" only under the light hold-out).
using StepParts = std::function<void(const char* part)>;

/// The loss's forward on `batch`: z from `seen` (the batch as DM sees it: DenImpl::squared_error), and RP's
/// squared error of the batch over `scored` (undefined: every valid observation), with its gradients.
SquaredError batch_error(Den& model, const PreparedObservations& seen, const PreparedObservations& batch,
                         const torch::Tensor& scored, const StepParts& parts = {});

/// lambda * mean((second difference of D along u)^2) / mean(D^2) (TrainerOptions::smoothness).
torch::Tensor smoothness_prior(Den& model, double weight);

/// The step's close, its gradients formed: Adam (train/adam_step.h), then the projection.
void optimiser_update(Den& model, torch::optim::Adam& optimiser, const StepParts& parts = {});

/// One optimiser step of fit() in one process on `batch`, the light hold-out drawn from `gen`. Returns the
/// batch's loss (Eq. 10 over the hidden observations under the hold-out; detached once a step is taken) with
/// its count of values; a count of 0 means nothing to fit and no step (an all-masked batch draws nothing).
SquaredError train_step(Den& model, torch::optim::Adam& optimiser, const PreparedObservations& batch,
                        const TrainerOptions& options, at::Generator& gen, const StepParts& parts = {});

}  // namespace den
