#pragma once
// Terms chosen per scene (`den fit --model auto`): which terms of the model of docs/design.md 3 a capture
// needs: cast-shadow visibility V, the shadowing term S, the Fresnel term F, the co-located reduction, and the
// sizes n_s and n_c. "Model only what a scene requires": a term stays only where the capture shows it.
//
// How: the training images (never the held-out ones) are split again, one in four validation images (the rotated
// pattern of held_out_images). Each candidate model is fitted by a short DEN fit (k-means start, den fit's
// trainer for a few epochs) to a seeded subsample of points on the other training images and scored by its RMSE
// on the validation images. Starting from the full model, each term in turn is dropped (and each size
// lowered) when that costs at most `tolerance` of the validation RMSE; otherwise it is kept. Every candidate is
// scored on the same points and images, so the comparisons are paired. The candidates together cost about as much
// as one short fit.
#include <den/train/app/run.h>

#include <nlohmann/json.hpp>

#include <vector>

namespace den {

struct TermSelectOptions {
  TermSelectOptions() = default;
  /// Points of each candidate fit (seeded subsample; all when fewer).
  TORCH_ARG(int64_t, points) = 3000;
  /// DEN epochs per candidate (a short fit).
  TORCH_ARG(int64_t, epochs) = 40;
  /// One in `validation_stride` training images validates.
  TORCH_ARG(int64_t, validation_stride) = 4;
  /// A simpler model is kept when its validation RMSE is at most (1 + tolerance) times the richer one's.
  TORCH_ARG(double, tolerance) = 0.005;
  /// n_s and n_c candidates, tried from the given size downwards.
  TORCH_ARG(std::vector<int64_t>, n_s_candidates) = std::vector<int64_t>{90, 45};
  TORCH_ARG(std::vector<int64_t>, n_c_candidates) = std::vector<int64_t>{9, 6, 3};
};

struct TermChoice {
  Capture capture;     ///< the capture under the chosen terms (its brdf; V dropped if visibility is not chosen)
  RunOptions options;  ///< the options with brdf, visibility and n_c as chosen
  /// {"chosen": {...}, "candidates": [{"terms", "rmse_validation", "seconds"}...], "rule", "seconds"}
  nlohmann::json report;
};

/// Choose the terms for `capture` (loaded as `options` say, with visibility when the capture has geometry).
TermChoice select_terms(const Capture& capture, const RunOptions& options,
                        const TermSelectOptions& select = TermSelectOptions());

}  // namespace den
