#pragma once
// DEN started from IO's tables (RunOptions::io_start, `den fit --io-start N`): N of IO's exact alternations
// (train/baselines/io.h) from the same k-means start as DEN's, whose tables B* then start DEN instead of the
// k-means tables. The encoder starts as before.
//
// Opt-in. Measured on DiLiGenT at den fit's defaults (README, "The frontier", the IO start): held out, 10
// alternations gained on goblet and the ball crop over three seeds (+0.14 and +0.32 dB in the means; the crop with
// 3) and on cat within the seeds' spread, and lost 0.20 dB on the 16-bit ball, whose IO tables fit the training
// lights' noise. The balls' training PSNR fell by 0.06-0.43 dB.
#include <den/data/observations.h>
#include <den/train/init.h>

#include <string>

namespace den {

struct IoStartOptions {
  IoStartOptions() = default;
  explicit IoStartOptions(int64_t alternations_) : alternations_(alternations_) {}
  /// IO's alternations (>= 1).
  TORCH_ARG(int64_t, alternations) = 1;
  /// At most this long (0: no limit); IO stops after the alternation in progress, keeping what it finished.
  TORCH_ARG(double, seconds) = 0.0;
  TORCH_ARG(double, f0) = 0.04;
  TORCH_ARG(uint64_t, seed) = 0;
};

struct IoStart {
  torch::Tensor B;               ///< [n_s + 1, n_c, C], the dtype of the k-means tables
  int64_t alternations = 0;      ///< IO's alternations taken
  std::string stop_reason;       ///< IO's: "iterations", "seconds" or "converged"
  double seconds = 0;            ///< IO's wall time
  double mse_start = 0;          ///< IO's training MSE at the k-means start (one-hot z) ...
  double mse_end = 0;            ///< ... and after its alternations
};

/// IO from `init` (a k-means start of `train`: its tables and its points' clusters as one-hot weights), its tables
/// after at most options.alternations() alternations. Refuses a start without clusters (a random start).
IoStart io_start(const PreparedObservations& train, const InitResult& init, const IoStartOptions& options);

}  // namespace den
