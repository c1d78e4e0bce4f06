#pragma once
// den fit and den eval as library calls: load a capture, hold out images, initialise, train with checkpoints,
// evaluate, and write the outputs.
#include <train/capture.h>
#include <train/init.h>
#include <train/trainer.h>

#include <nlohmann/json.hpp>

#include <string>

namespace den {

struct RunOptions {
  RunOptions() = default;
  TORCH_ARG(std::string, data) = "";     ///< DiLiGenT folder; "" = built-in synthetic capture
  TORCH_ARG(std::string, out) = "";      ///< output folder ("" = write nothing)
  /// Number of bases; 0: the capture's known number (the synthetic sphere's 3), else 9.
  TORCH_ARG(int64_t, n_c) = 0;
  TORCH_ARG(InitMethod, init) = InitMethod::KMeans;
  TORCH_ARG(int64_t, test_stride) = 8;   ///< every test_stride-th image held out (0: none)
  TORCH_ARG(int64_t, drop_first) = 0;
  TORCH_ARG(BrdfOptions, brdf) = BrdfOptions();
  TORCH_ARG(TrainerOptions, trainer) = TrainerOptions();
  TORCH_ARG(bool, resume) = false;
  TORCH_ARG(bool, progress) = true;
};

/// Everything den fit prints and writes to metrics.json.
nlohmann::json run_fit(const RunOptions& options);

/// Recompute the metrics of a saved model (an output folder of run_fit) on `data` ("" = the data it was fitted
/// to, from its model.json).
nlohmann::json run_eval(const std::string& model_dir, const std::string& data);

}  // namespace den
