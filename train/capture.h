#pragma once
// A capture as den fit and den eval see it: observations from any loader (the built-in synthetic sphere or a
// DiLiGenT folder), with what the outputs need to map points back to an image, and the split into training
// and held-out images.
#include <den/data/observations.h>

#include <string>
#include <vector>

namespace den {

struct Capture {
  std::string name;              ///< "synthetic" or the DiLiGenT object's name
  std::string source;            ///< the folder, or "built-in synthetic"
  Observations obs;
  BrdfOptions brdf;
  double f0 = 0.04;              ///< Schlick F0 the model should use
  int64_t height = 0, width = 0; ///< image size (0: no image space)
  torch::Tensor pixel_index;     ///< [n_p] row * width + col, or undefined
  std::vector<std::string> image_names;
  torch::Tensor B_true, z_true;  ///< the known answer (synthetic only)
  int bit_depth = 0;             ///< 8 or 16 for quantised captures, 0 for float
};

struct CaptureOptions {
  CaptureOptions() = default;
  /// Leading images to drop (DiLiGenT's bear: 20).
  TORCH_ARG(int64_t, drop_first) = 0;
  TORCH_ARG(BrdfOptions, brdf) = BrdfOptions();
  TORCH_ARG(uint64_t, seed) = 0;
};

/// `data` empty: the built-in synthetic capture (seeded); otherwise a DiLiGenT folder.
Capture load_capture(const std::string& data, const CaptureOptions& options);

/// Images j with j % stride == stride - 1 are held out (stride 8: every 8th image); stride 0: none.
std::vector<int64_t> held_out_images(int64_t m, int64_t stride);

/// The observations of the images in `images` (0-based, along dim 1).
Observations select_images(const Observations& obs, const std::vector<int64_t>& images);

/// The complement of `images` in [0, m).
std::vector<int64_t> other_images(int64_t m, const std::vector<int64_t>& images);

}  // namespace den
