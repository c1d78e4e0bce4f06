#pragma once
// How run_fit fits one method to a prepared capture: DEN (fit_den: its start, its share of the budget, training
// with checkpoints, the closing refinement of the weights) or a baseline (fit_baseline, through the method
// registry: train/app/method.h), and DEN's model as den fit makes it and den eval loads it.
#include <den/modules/den.h>
#include <den/train/app/phase_clock.h>
#include <den/train/app/prepared_capture.h>
#include <den/train/distributed/data_parallel.h>
#include <den/train/fitted_svbrdf.h>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <memory>

namespace den {

/// A method's fit and how it went (for metrics.json: epochs, seconds, stop_reason, timings, ...); `fit` is
/// null on the ranks but 0 of a data-parallel fit (rank 0 reports).
struct Fitted {
  std::unique_ptr<FittedSvbrdf> fit;
  nlohmann::json run;
};

/// What a rank of a data-parallel fit trains on: its shard of the training points (all of them in one process),
/// with the hash of all of them, so that a run resumes under any world size.
struct TrainingShard {
  DataParallel parallel;
  PreparedObservations own;  ///< this rank's points (a data-parallel fit only)
  const PreparedObservations& data(const CaptureSplit& s) const { return parallel.distributed() ? own : s.prep_train; }
};
TrainingShard training_shard(const RunOptions& o, const CaptureSplit& split, bool with_hash = true);

/// DEN of n_c bases for the capture, its encoder initialised from `seed` (Glorot), in `dtype`.
Den make_model(int64_t n_c, const Capture& c, uint64_t seed, bool exact_shadowing, torch::ScalarType dtype);

/// DEN's result as a fit named `method`: z from the encoder on the training observations, over a snapshot of
/// its model.
std::unique_ptr<FittedSvbrdf> den_result(const std::string& method, Den& model, const CaptureSplit& s);

/// DEN (o.method() one of DEN's), trained with checkpoints in `out` ("" : none) under o.trainer()'s budget for
/// the whole fit.
Fitted fit_den(const RunOptions& o, const PreparedCapture& pc, const std::filesystem::path& out);

/// A baseline (o.method() one with a fit in the registry), within o.trainer()'s budget and iteration cap.
Fitted fit_baseline(const RunOptions& o, const PreparedCapture& pc);

}  // namespace den
