#pragma once
// Cast shadows the height field misses, read off the training photographs as horizon maps
// (den/scene/shadow_horizons.h), and kept only where they predict the shadows of images they were not fitted to.
//
// After the split and the faulty-image screening, on a normal-map capture with the height field's V:
//  1. a first fit of the training images: IO's tables from a seeded subsample of points (ShadowRefineOptions);
//     a point's exact z under them (one z step) gives its rendering as if every light reached it;
//  2. the decision, on every (n_p / decision_points)-th point: horizons fitted to three in four training images,
//     scored on the fourth (every 4th training image: a validation split of the training lights; the held-out
//     images are never read), adopted only if they lower the validation images' squared error, against the
//     height field's V, by more than min_validation_gain;
//  3. adopted: horizons fitted to every training image at every point give the capture's V for all images
//     (training and held out); the split is prepared again with it. Every method then fits and scores through
//     that V.
// metrics.json's "shadow_horizons" says what was tried, the validation figures and what was adopted.
#include <den/scene/shadow_horizons.h>
#include <den/train/app/split.h>

#include <nlohmann/json.hpp>

namespace den {

struct ShadowRefineOptions {
  ShadowRefineOptions() = default;
  TORCH_ARG(ShadowHorizonOptions, horizons) = ShadowHorizonOptions();
  /// The first fit: IO with n_c bases and `iterations` alternations on `points` points (seeded), then one z
  /// step for every point.
  TORCH_ARG(int64_t, points) = 3000;
  TORCH_ARG(int64_t, n_c) = 3;
  TORCH_ARG(int64_t, iterations) = 2;
  /// The decision is taken on every (n_p / decision_points)-th point (0: every point); adopted horizons are then
  /// fitted at every point.
  TORCH_ARG(int64_t, decision_points) = 10000;
  /// One training image in this many validates the horizons fitted to the others.
  TORCH_ARG(int64_t, validation_every) = 4;
  /// Horizons are adopted when they remove more than this share of the validation images' squared error.
  TORCH_ARG(double, min_validation_gain) = 0.005;
  TORCH_ARG(uint64_t, seed) = 0;
};

struct ShadowRefinement {
  bool tried = false;    ///< false: not a normal-map capture with a height field's V, or too few images
  bool adopted = false;
  ShadowHorizons horizons;       ///< fitted to every training image (defined when adopted)
  torch::Tensor V;               ///< [n_p, m] the capture's V with the horizons (defined when adopted)
  double validation_sse_geometric = 0, validation_sse_horizons = 0;
  int64_t validation_images = 0;
  int64_t validation_points = 0;  ///< the points the decision was taken on
  double changed_fraction = 0;   ///< share of the capture's valid observations whose V changed (when adopted)
  double seconds = 0;
  nlohmann::json report() const;  ///< metrics.json's "shadow_horizons"
};

/// Try horizons on `capture` (its V from the height field) with the split's training images.
ShadowRefinement refine_shadows(const Capture& capture, const CaptureSplit& split,
                                const ShadowRefineOptions& options = ShadowRefineOptions());

/// The horizons of a fit, saved beside it (shadow_horizons.pt) and read back by den eval, relight and export.
void write_shadow_horizons(const std::string& path, const ShadowHorizons& horizons);
ShadowHorizons read_shadow_horizons(const std::string& path, int64_t n_p);
/// `h` checked as read from `where` (elevation [n_p, S] float64 in [-pi, pi]; set [n_p, S] of 0 and 1, any integer
/// or bool dtype, returned as bool); throws c10::Error naming `where` and the field.
ShadowHorizons checked_horizons(ShadowHorizons h, int64_t n_p, const std::string& where);

}  // namespace den
