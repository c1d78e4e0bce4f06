#pragma once
// What den fit writes into its output folder, every file written to a temporary name and renamed, so a stop at
// any moment leaves the previous file or the new one, never half of one; and what den eval reads back.
#include <den/train/app/split.h>
#include <den/train/fitted_svbrdf.h>

#include <filesystem>
#include <map>
#include <string>

namespace den {

/// [n_p, K] per-point values as an [H, W, K] float32 image of the capture (zero outside the points).
torch::Tensor to_image(const Capture& capture, const torch::Tensor& values);

/// `text` into `path` atomically.
void write_text(const std::filesystem::path& path, const std::string& text);

/// basis.json (the fit's parameters) and, for a tabulated fit, basis.csv. Refuses NaN or Inf.
void write_basis(const std::filesystem::path& dir, const FittedSvbrdf& fit);

/// Every tensor of the fit (FittedSvbrdf::state), for den eval.
void write_state(const std::filesystem::path& path, const FittedSvbrdf& fit);
std::map<std::string, torch::Tensor> read_state(const std::filesystem::path& path);

/// Error maps are shown this much brighter than the photo they belong to (images/display.json states it).
constexpr double kErrorDisplayGain = 10.0;

/// weights.exr (the blend-weight map) and images/: photo, rendering and error of the first held-out image and
/// of the first and middle training images, or of every image with `all`; for a texture-space capture each is
/// a map of that view's observations over the texture. EXRs are linear; PNGs are display-referred
/// (den/io/display.h) with one exposure for the set, taken from the shown three photos, and the error maps at
/// kErrorDisplayGain times it; images/display.json states both. contact_sheet.png: photo, render and error of
/// the shown three, a row each. Nothing for a capture without an image space.
void write_images(const std::filesystem::path& dir, const FittedSvbrdf& fit, const Capture& capture,
                  const CaptureSplit& split, bool all = false);

/// trace.csv: seconds, mse, rmse, psnr_db per point of the fit's trace.
void write_trace(const std::filesystem::path& path, const FittedSvbrdf& fit);

}  // namespace den
