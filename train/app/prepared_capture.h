#pragma once
// A capture made ready for den fit: loaded, adjusted (dtype, normal noise, the general model), its terms chosen
// (auto_terms), split into training and held-out images, screened for faulty images, and its shadows refined
// by horizon maps where they predict the photographs better.
#include <den/scene/shadow_horizons.h>
#include <den/train/app/run_options.h>
#include <den/train/app/split.h>

#include <nlohmann/json.hpp>

namespace den {

/// A capture loaded as `options` say (data, drop_first, brdf, dtype, normal noise, general model, seed) and split
/// into prepared training and held-out images (test_stride): what run_fit fits, prepared once.
struct PreparedCapture {
  Capture capture;
  CaptureSplit split;
  /// What was decided while preparing, for metrics.json: "faulty_images" (train/app/faulty_images.h) and,
  /// with auto_terms, "terms" (train/app/term_select.h).
  nlohmann::json report = nlohmann::json::object();
  /// The options the capture was prepared under (auto_terms resolved: brdf, visibility and n_c as chosen).
  RunOptions options;
  /// The horizons in capture.obs.V (train/app/shadow_refine.h); an undefined elevation: none adopted.
  ShadowHorizons shadow_horizons;
};
PreparedCapture load_prepared_capture(const RunOptions& options);

/// The same on a capture loaded already (as load_capture returns it for `options`): adjusted (dtype, noise,
/// general model), its terms chosen (auto_terms), split, and screened for faulty images.
PreparedCapture prepare_capture(Capture capture, const RunOptions& options);

/// How `o` loads its capture: drop_first, brdf, the seed, texture_size, visibility.
CaptureOptions capture_options(const RunOptions& o);

/// The capture transformed as the options say (all but loading it): its dtype, its normals perturbed by
/// `noise_deg` (seeded), and a co-located capture expanded to the general model.
Capture adjust_capture(Capture capture, torch::ScalarType dtype, double noise_deg, bool general, uint64_t seed);

/// The faulty images left out of both splits (capture indices; none when `o` keeps them).
nlohmann::json excluded_images(const RunOptions& o, const PreparedCapture& pc);

}  // namespace den
