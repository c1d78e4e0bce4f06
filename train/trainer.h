#pragma once
// Training the DEN (paper Sec. 4, docs/design.md 5): Adam over mini-batches of points, DM's copy of B* refreshed from
// RP after every batch, D >= 0 and k_d >= 0 projected after every step; stopping by epochs, a time budget or a
// plateau; checkpoints with exact resume. Deterministic under a seed and a thread count. One step of it, and
// its optimiser, are in train/train_step.h.
#include <den/data/observation_source.h>
#include <den/modules/den.h>
#include <den/train/checkpoint.h>
#include <den/train/distributed/data_parallel.h>

#include <functional>
#include <vector>

namespace den {

struct TrainerOptions {
  TrainerOptions() = default;
  // The defaults are den fit's (examples/cli reads them from here); the budget stops the larger captures first.
  /// Total epochs of the run (a resumed run continues up to this count).
  TORCH_ARG(int64_t, epochs) = 200;
  /// Wall-clock budget of training in seconds, over all resumed parts (0: none); checked after each batch, so the
  /// last epoch may end part-way (it counts as an epoch: a resumed run starts the next one).
  TORCH_ARG(double, seconds) = 100.0;
  /// Stop when the training PSNR has not improved by plateau_min_db over this many epochs (0: never).
  TORCH_ARG(int64_t, plateau_epochs) = 0;
  TORCH_ARG(double, plateau_min_db) = 0.01;
  /// Points per mini-batch.
  TORCH_ARG(int64_t, batch_size) = 1024;
  /// Adam learning rate of the encoder.
  TORCH_ARG(double, lr) = 1e-2;
  /// Adam learning rate of B*, relative to the mean of its NDF entries at the start (Adam's steps have the
  /// size of the learning rate whatever the gradient's scale, while tables of shiny bases reach values of 100
  /// and more: a rate in the encoder's units would take thousands of steps to move them).
  TORCH_ARG(double, lr_basis) = 1e-2;
  TORCH_ARG(uint64_t, seed) = 0;
  /// Weight of a smoothness prior on the NDF tables: lambda * mean((second difference of D along u)^2) /
  /// mean(D^2), scale-free. A real NDF is smooth in u, while samples that only a few training lights reach
  /// can otherwise fit noise and generalise worse to new lights (0: off, the paper's loss).
  TORCH_ARG(double, smoothness) = 0.0;
  /// Light hold-out: in every batch each observation is hidden from DM with this probability, and the loss is
  /// taken over the hidden ones only, so z must predict lights it did not see (0: off, the paper's loss).
  /// Against over-fitting where per-point weights can fit each training light's own errors (measured:
  /// docs/results.md).
  TORCH_ARG(double, light_holdout) = 0.5;
  /// Over the last lr_decay of the run (its progress by epochs or by the budget, whichever is further on), both
  /// rates fall along a half cosine to 2 % of their value, so that a fit ends on small steps instead of a noisy
  /// sample of Adam at full rate (0: constant rates, the paper's; measured: docs/results.md).
  TORCH_ARG(double, lr_decay) = 0.5;
  /// Train from a copy of the observations in half precision (den::HalfObservations: I, P and what is made from
  /// them rounded to 11 significant bits, each batch converted back), half the bytes streamed per epoch; the
  /// closing loss of the fit is over that copy too (den fit's metrics read the observations as given). Off by
  /// default (its trade is measured in docs/performance.md).
  TORCH_ARG(bool, half_observations) = false;
  /// Checkpoint file ("" : none), written every checkpoint_epochs epochs (0: not by count), every
  /// checkpoint_seconds seconds (0: not by time), and at the end.
  TORCH_ARG(std::string, checkpoint) = "";
  TORCH_ARG(int64_t, checkpoint_epochs) = 1;
  TORCH_ARG(double, checkpoint_seconds) = 0.0;
  /// Continue from `checkpoint` if it exists (refused when its fingerprint differs).
  TORCH_ARG(bool, resume) = false;
  /// What a resumed run must match; the trainer adds its own options and a hash of the data.
  TORCH_ARG(Fingerprint, fingerprint) = Fingerprint();
  /// A data-parallel fit (train/distributed/data_parallel.h): `data` is this rank's shard of the points, the
  /// batches are drawn over all of them, and the losses and gradients are summed over the ranks, so that every
  /// rank steps to the same model; only rank 0 writes the checkpoint, and every rank reads it to resume (any
  /// world size). Not part of the fingerprint. Default: one process.
  TORCH_ARG(DataParallel, parallel) = DataParallel();
};

struct EpochLog {
  int64_t epoch = 0;
  double loss = 0;     ///< training MSE of the epoch's batches, each at the moment it was trained on
  double psnr_db = 0;  ///< -10 log10(loss)
  double seconds = 0;  ///< training wall time up to the end of the epoch
};

struct FitResult {
  std::vector<EpochLog> history;
  double loss = 0;     ///< MSE over all of the data after the last epoch
  double psnr_db = 0;
  double seconds = 0;
  int64_t epochs = 0;
  int64_t resumed_from = 0;  ///< epoch the run was resumed at (0: a fresh run)
  std::string stop_reason;   ///< "epochs", "seconds" or "plateau"
  int64_t steps = 0;         ///< optimiser steps this run took (a resumed run: since the resume)
  /// A data-parallel fit: seconds this rank spent in the steps' all-reduces, waiting for the slowest rank
  /// included (0 in one process).
  double allreduce_seconds = 0;
};

/// One batch under the light hold-out (TrainerOptions::light_holdout): DM sees `seen` (the hidden observations'
/// DM weights zeroed), and the loss scores `hidden` ([n_p, m] bool) of the batch's rendering.
struct HeldOutLights {
  PreparedObservations seen;
  torch::Tensor hidden;
};
/// The hold-out drawn as the trainer draws it: each observation hidden with probability `fraction`
/// (den/util/random_mask.h: one draw of `gen` per batch).
/// The second form takes the pattern `hidden` ([n_p, m] bool) as given: a data-parallel rank's part of the
/// batch's draw.
HeldOutLights hold_out_lights(const PreparedObservations& batch, double fraction, at::Generator& gen);
HeldOutLights hold_out_lights(const PreparedObservations& batch, const torch::Tensor& hidden);

/// The hash of prepared observations a checkpoint's fingerprint holds ("data"): what a resumed run must match.
std::string hash_observations(const PreparedObservations& data);

/// MSE (Eq. 10) of the model over all of `data`, evaluated in batches without gradients; with a communicator
/// of several ranks, over every rank's `data` (each its shard), the same value on all of them.
double evaluate_mse(Den& model, const PreparedObservations& data, int64_t batch_size = 4096,
                    const Communicator& communicator = Communicator());
/// The same over any source (e.g. an observation file: den/data/observation_file.h), read batch by batch.
double evaluate_mse(Den& model, const ObservationSource& data, int64_t batch_size = 4096,
                    const Communicator& communicator = Communicator());

/// What the training steps read of `data`, as fit() lays it out: each point's valid observations first when that
/// drops a quarter of the columns or more (PreparedObservations::compacted; the ranks of a data-parallel fit
/// decide together), and without the cosines (the parametric baselines' input; DEN's layers never read them,
/// so the batches do not gather them: 16 of 85 bytes per observation).
PreparedObservations training_layout(const PreparedObservations& data, const Communicator& comm = Communicator());

/// Train `model` on `data` (in a data-parallel fit, this rank's shard: TrainerOptions::parallel); `on_epoch`
/// (optional) sees each epoch's log as it ends (every rank sees the same logs). A stop request
/// (den/util/interrupt.h: SIGINT or SIGTERM once den::install_stop_handlers() is called, or den::request_stop())
/// ends the run after the batch it is on: the checkpoint, if one is set, is written holding the epoch part-way
/// (a resumed run finishes it exactly), then den::Interrupted is thrown.
FitResult fit(Den& model, const PreparedObservations& data, const TrainerOptions& options,
              const std::function<void(const EpochLog&)>& on_epoch = {});

/// The same from any source, read batch by batch: an observation file (den/data/observation_file.h) keeps the
/// fit's resident memory near one batch's rows. The source is trained in its own layout (no compaction).
FitResult fit(Den& model, const ObservationSource& data, const TrainerOptions& options,
              const std::function<void(const EpochLog&)>& on_epoch = {});

}  // namespace den
