#pragma once
// DEN started from IO's tables (RunOptions::io_start, `den fit --io-start N|auto`): IO's exact alternations
// (train/baselines/io.h) from the same k-means start as DEN's, whose tables B* then start DEN instead of the
// k-means tables. The encoder starts as it does from the k-means tables.
//
// Two forms:
//   - N alternations on every training image (validation_every 0): what `--io-start N` asks;
//   - validated (validation_every >= 2): IO fits all but every validation_every-th training image, and after each
//     z step the tables it solved under are scored by the squared error of the validating images under that
//     step's weights (the held-out images are never read). IO stops after `patience` z steps without a better
//     score, at `alternations` or at the budget; the best-scoring tables start DEN, and only if they score better
//     than the k-means start's own tables (the first z step's score) by more than min_validation_gain. Where IO's
//     tables fit the training lights' noise (the DiLiGenT balls), the score says so and DEN keeps its own start.
//
// den fit's default is the validated form (RunOptions::io_start, kIoStartAuto); its figures on DiLiGenT are in
// docs/results.md.
#include <den/data/observations.h>
#include <den/model/tabulated_svbrdf.h>
#include <den/train/init.h>

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace den {

struct IoStartOptions {
  IoStartOptions() = default;
  explicit IoStartOptions(int64_t alternations_) : alternations_(alternations_) {}
  /// IO's alternations (>= 1), at most.
  TORCH_ARG(int64_t, alternations) = 1;
  /// At most this long (0: no limit); IO stops after the alternation in progress, keeping what it finished.
  TORCH_ARG(double, seconds) = 0.0;
  TORCH_ARG(uint64_t, seed) = 0;
  /// 0: no validation; >= 2: every validation_every-th training image validates (see above).
  TORCH_ARG(int64_t, validation_every) = 0;
  /// Validated: stop after this many z steps (>= 1) that do not improve on the best score.
  TORCH_ARG(int64_t, patience) = 2;
  /// Validated: IO's tables start DEN only if they lower the k-means tables' score by more than this fraction.
  TORCH_ARG(double, min_validation_gain) = 0.002;
};

struct IoStart {
  torch::Tensor B;               ///< [n_s + 1, n_c, C], the dtype of the k-means tables (init.B when not adopted)
  bool adopted = true;           ///< B is IO's (false: validated, and no IO tables scored better than the start's)
  int64_t alternations = 0;      ///< IO's alternations begun (validated, the last may be its z step alone)
  int64_t table_steps = 0;       ///< table steps behind B (0: the k-means tables)
  std::string stop_reason;       ///< IO's: "iterations", "seconds", "converged", or "validation" (patience)
  double seconds = 0;            ///< IO's wall time, validation included
  double mse_start = 0;          ///< IO's training MSE (on the images it fits) at the k-means start (one-hot z) ...
  double mse_end = 0;            ///< ... and after its alternations
  /// Validated: the validating images' MSE after each z step, i.e. of the tables after k table steps (k = 0: the
  /// k-means tables) under that step's weights; and how many images validated.
  std::vector<double> validation_mse;
  int64_t validation_images = 0;
  /// metrics.json's "io_start" (without what the caller asked).
  nlohmann::json report() const;
};

/// The validated start's stopping rule: the best score so far (lowest), and a stop once `patience` scores in a
/// row have not beaten it.
class BestScore {
 public:
  explicit BestScore(int64_t patience);
  /// Record the next score; true while IO should go on (fewer than `patience` scores in a row not below the best).
  bool add(double score);
  int64_t best_index() const { return best_index_; }  ///< -1 before the first score
  double best() const { return best_; }
  bool patience_ran_out() const { return since_best_ >= patience_; }

 private:
  int64_t patience_, count_ = 0, best_index_ = -1, since_best_ = 0;
  double best_ = 0;
};

/// IO from `init` (a k-means start of `train`: its tables and its points' clusters as one-hot weights), its tables
/// after at most options.alternations() alternations, validated or not. `model` is the DEN model IO starts: IO's
/// fixed Fresnel is its F0 (TabulatedSvbrdf::given_f0). Refuses a start without clusters (a random
/// start), and a validation split that leaves fewer than validation_every images to fit.
IoStart io_start(const PreparedObservations& train, const InitResult& init, const TabulatedSvbrdf& model,
                 const IoStartOptions& options);

}  // namespace den
