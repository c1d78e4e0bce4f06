#pragma once
// How a data-parallel fit divides its points (train/distributed/communicator.h): each rank holds a contiguous
// block of the capture's points, the batches are drawn from one permutation of all of them (every rank draws the
// same), and each rank trains on its own part of every batch. The sums of the loss and of its gradients are
// all-reduced, so the steps, and every rank's B* and encoder, are those of one process with the same batches.
#include <den/train/distributed/communicator.h>

#include <string>
#include <vector>

namespace den {

/// The points [begin, end) of `total` that one rank holds.
struct PointShard {
  int64_t begin = 0, end = 0, total = 0;
  int64_t size() const { return end - begin; }
  /// Rank `rank` of `world_size`'s block: the points split as evenly as possible, in order.
  static PointShard of(int64_t total, int rank, int world_size);
  /// The whole of `total` points (one process).
  static PointShard all(int64_t total) { return of(total, 0, 1); }
  /// int64 [size()]: begin, begin + 1, ..., end - 1.
  torch::Tensor indices() const;
};

/// What the trainer and the initialisation need to fit one rank's points as part of the whole. Default: one
/// process, its data all the points.
struct DataParallel {
  Communicator communicator;
  /// This rank's points; total 0: the data given is all of them.
  PointShard shard;
  /// The checkpoint fingerprint's hash of all of the data ("" : the trainer hashes the data it is given). The
  /// same for any world size, so a run may resume with another number of ranks.
  std::string data_hash;

  bool distributed() const { return communicator.distributed(); }
};

}  // namespace den

namespace den {

/// One all-reduce for a data-parallel step: the gradients of `params` (each rank's own; undefined counts as
/// zero) replaced by their sums over the ranks, and `values` (small per-rank figures: an error sum, counts, flags,
/// clocks) summed along with them, returned. The sums are formed in float64 whatever the parameters' dtype.
std::vector<double> reduce_step(const Communicator& communicator, const std::vector<torch::Tensor>& params,
                                const std::vector<double>& values);

}  // namespace den
