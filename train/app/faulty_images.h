#pragma once
// Images the scene cannot explain: real captures hold faulty photographs (DiLiGenT's full
// bear has 20: a wrong exposure or a light other than the calibrated one), which no model term fits and which
// drag every fit towards them. den finds them after a first short fit and leaves them out of training and of
// scoring, saying so; RunOptions::keep_faulty_images keeps them.
//
// The statistic, per image j: s_j = the median, over the image's valid observations of a subsample of points, of
// |log((I + e) / (I^ + e))|, e = 0.005 (half a percent of full scale keeps dark pixels from dominating), with I^
// from a first fit of every training image (IO, FaultyImageOptions). A median over observations ignores the few
// that no model fits in a good image (a highlight's peak, a missed shadow) and sees an error spread over the
// whole image. Across images, log s_j is scored robustly: z_j = (log s_j - median) / (1.4826 MAD), and images
// with z_j > threshold are faulty. The default threshold sits above every image of the five DiLiGenT objects in
// ../shared (and the 16-bit ball), and below most images scaled by 2 or photographed under another light
// (docs/results.md has the z-scores).
#include <den/train/app/split.h>

#include <nlohmann/json.hpp>

#include <vector>

namespace den {

struct FaultyImageOptions {
  FaultyImageOptions() = default;
  /// Robust z-score above which an image is faulty.
  TORCH_ARG(double, threshold) = 5.0;
  /// Points of the first fit (a seeded subsample; all when fewer).
  TORCH_ARG(int64_t, points) = 2000;
  /// The first fit: IO with this many bases and alternations.
  TORCH_ARG(int64_t, n_c) = 3;
  TORCH_ARG(int64_t, iterations) = 1;
  /// Captures with fewer images are not screened (a median over a handful of images says nothing).
  TORCH_ARG(int64_t, min_images) = 12;
  TORCH_ARG(uint64_t, seed) = 0;
};

struct FaultyImages {
  std::vector<int64_t> images;   ///< the faulty images (0-based capture indices), increasing
  std::vector<double> statistic; ///< [m] s_j of every image (0 where it has no valid observation)
  std::vector<double> z;         ///< [m] its robust z-score
  double seconds = 0;
  bool screened = false;         ///< false: too few images (min_images) or points to screen
};

/// Screen every image of `split` (training and held out) against a first fit of its training images.
FaultyImages find_faulty_images(const Capture& capture, const CaptureSplit& split,
                                const FaultyImageOptions& options = FaultyImageOptions());

/// {"screened", "threshold", "statistic": "median |log((I + 0.005) / (I^ + 0.005))|", "images": [{"index",
/// "name", "split", "statistic", "z"}], "kept": keep, "seconds"}: what metrics.json says.
nlohmann::json faulty_images_json(const FaultyImages& faulty, const Capture& capture, const CaptureSplit& split,
                                  const FaultyImageOptions& options, bool kept);

}  // namespace den
