#pragma once
// n_c selection (paper Sec. 5.6): fit each candidate n_c, score it on the held-out images, and pick the
// smallest n_c whose held-out RMSE is within a stated tolerance of the best. The paper picks n_c the same way
// (brute force); holding images out makes the choice one that generalises to new lights.
#include <den/train/app/run.h>

#include <vector>

namespace den {

struct NcSweepOptions {
  NcSweepOptions() = default;
  TORCH_ARG(std::vector<int64_t>, candidates) = std::vector<int64_t>{1, 2, 3, 4, 5, 6, 7, 9};
  /// Pick the smallest n_c with held-out RMSE <= (1 + tolerance) * the best held-out RMSE (0.01: within 1 %,
  /// about 0.09 dB of PSNR).
  TORCH_ARG(double, tolerance) = 0.01;
};

struct NcSweepRow {
  int64_t n_c = 0;
  double psnr_db = 0, psnr_test_db = 0, rmse = 0, rmse_test = 0, seconds = 0;
};

struct NcSweepResult {
  std::vector<NcSweepRow> rows;
  int64_t chosen = 0;
  nlohmann::json chosen_metrics;  ///< run_fit's result for the chosen n_c
};

/// Run run_fit(options) for every candidate (options.n_c() is ignored; options.test_stride() must hold images
/// out). With options.out() set, each fit writes into out/nc_sweep/nc<K>/, the chosen fit's files are copied
/// into out/, and the sweep is written as out/nc_sweep.csv and out/nc_sweep.png (when gnuplot is there).
NcSweepResult sweep_nc(const RunOptions& options, const NcSweepOptions& sweep = NcSweepOptions());

}  // namespace den
