#pragma once
// Training the DEN (paper Sec. 4, DESIGN.md 5): Adam over mini-batches of points, DM's copy of B* refreshed from
// RP after every batch, D >= 0 and k_d >= 0 projected after every step.
#include <modules/den.h>

#include <functional>
#include <vector>

namespace den {

struct TrainerOptions {
  TrainerOptions() = default;
  TORCH_ARG(int64_t, epochs) = 30;
  /// Wall-clock budget in seconds (0: none); training stops after the epoch that crosses it.
  TORCH_ARG(double, seconds) = 0.0;
  /// Points per mini-batch.
  TORCH_ARG(int64_t, batch_size) = 1024;
  TORCH_ARG(double, lr) = 1e-2;
  TORCH_ARG(uint64_t, seed) = 0;
};

struct EpochLog {
  int64_t epoch = 0;
  double loss = 0;     ///< training MSE over all valid observations after the epoch
  double psnr_db = 0;  ///< -10 log10(loss)
  double seconds = 0;  ///< wall time since the start of training
};

struct FitResult {
  std::vector<EpochLog> history;
  double loss = 0;
  double psnr_db = 0;
  double seconds = 0;
  int64_t epochs = 0;
};

/// MSE (Eq. 10) of the model over all of `data`, evaluated in batches without gradients.
double evaluate_mse(Den& model, const PreparedObservations& data, int64_t batch_size);

/// PSNR in dB for values in [0, 1]: -10 log10(mse).
double psnr_from_mse(double mse);

/// Train `model` on `data`; `on_epoch` (optional) sees each epoch's log as it ends.
FitResult fit(Den& model, const PreparedObservations& data, const TrainerOptions& options,
              const std::function<void(const EpochLog&)>& on_epoch = {});

}  // namespace den
