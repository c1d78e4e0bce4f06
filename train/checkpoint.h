#pragma once
// Checkpoints of a training run: model, optimiser state, RNG state, epoch, history and a fingerprint of the
// data and options. Written atomically (a temporary file, then rename), so a crash or SIGKILL at any moment
// leaves either the previous checkpoint or the new one, never a half-written file.
#include <den/modules/den.h>

#include <den/util/hash.h>

#include <map>
#include <string>
#include <vector>

namespace den {

/// What must match for a run to be resumed: "data" (a hash of I, P, L, M) and the options that shape the
/// optimisation (n_c, n_s, learning rates, batch size, seed, ...), as strings.
using Fingerprint = std::map<std::string, std::string>;


/// An epoch that a stop request (den/util/interrupt.h) ended part-way: its order of the points, where the next
/// batch starts and the loss sums so far, so that a resumed run finishes that epoch exactly as an uninterrupted
/// run would. An undefined `order` means the checkpoint is at an epoch boundary.
struct EpochCursor {
  torch::Tensor order;  ///< [n_p] int64, a permutation of the points
  int64_t next = 0;     ///< offset in `order` of the next batch
  double sse = 0;       ///< sum over the epoch's batches so far of (batch MSE x its count of values)
  int64_t values = 0;   ///< their count of values

  bool active() const { return order.defined(); }
};

struct CheckpointMeta {
  int64_t epoch = 0;        ///< epochs completed
  double seconds = 0;       ///< training wall time so far
  double basis_lr = 0;      ///< the absolute learning rate of B* (set from the initial table's scale)
  std::vector<double> loss_history;
  std::vector<double> seconds_history;
  Fingerprint fingerprint;
  EpochCursor cursor;       ///< the epoch after `epoch`, if a stop request ended it part-way
};

/// Write model, optimiser, generator state and meta to `path` atomically.
void save_checkpoint(const std::string& path, Den& model, torch::optim::Optimizer& optimiser,
                     const at::Generator& generator, const CheckpointMeta& meta);

/// Read `path` into the model, optimiser and generator. Refuses (c10::Error naming the file) when the stored
/// fingerprint differs from `expected` (naming every difference), and when the file is not a whole den
/// checkpoint of this model: unreadable, a field missing or of the wrong type, a tensor of another shape or
/// dtype than the model's, a non-finite parameter, an optimiser state that does not match the parameters. On
/// refusal nothing is modified.
CheckpointMeta load_checkpoint(const std::string& path, Den& model, torch::optim::Optimizer& optimiser,
                               at::Generator& generator, const Fingerprint& expected);

/// Only the model's parameters and buffers from a checkpoint (for evaluation); refused, and nothing modified, as
/// load_checkpoint refuses.
void load_model_state(const std::string& path, Den& model);

}  // namespace den
