#pragma once
// Multi-channel OpenEXR images (OpenEXR 3, Debian's libopenexr-dev): any number of named float32 or half
// channels, e.g. the per-point maps of a fitted SVBRDF (blend weights z_0..z_{n_c-1}, albedo R/G/B, normals).
#include <torch/torch.h>

#include <cstdint>
#include <string>
#include <vector>

namespace den {

enum class ExrPixelType { Half, Float };
enum class ExrCompression { None, Zip, Piz };

struct ExrWriteOptions {
  ExrWriteOptions() = default;
  /// Storage type of every channel unless channel_types is given. Half keeps about 3 significant digits and
  /// a range of 6e-5 to 65504 (larger values become Inf); Float stores the float32 value exactly.
  TORCH_ARG(ExrPixelType, pixel_type) = ExrPixelType::Float;
  /// Per-channel storage types, in the order of channel_names; empty: pixel_type for all.
  TORCH_ARG(std::vector<ExrPixelType>, channel_types);
  /// Zip (lossless, scanline blocks of 16) suits smooth float maps; Piz is lossless too and better for noisy
  /// half images.
  TORCH_ARG(ExrCompression, compression) = ExrCompression::Zip;
};

/// Write `image` [H, W, K] (float32 or float64; float64 is rounded to float32 first) as a scanline OpenEXR
/// file with K channels named channel_names (K distinct, non-empty names). NaN and Inf are stored as given
/// (HDR data may hold them). The file is written to path + ".tmp" and renamed into place, so a reader never
/// sees a partial file. Throws c10::Error naming the path on bad input or an I/O failure.
void write_exr(const std::string& path, const torch::Tensor& image, const std::vector<std::string>& channel_names,
               const ExrWriteOptions& options = {});

struct ExrImage {
  /// [H, W, K] float32 (half channels are widened exactly), channels in the file's order, which OpenEXR keeps
  /// sorted by name (so it may differ from the order they were written in: look channels up by name).
  torch::Tensor pixels;
  std::vector<std::string> channel_names;   ///< K names, in the order of pixels' last dimension
  std::vector<ExrPixelType> channel_types;  ///< how each channel is stored in the file

  /// Index of `name` in channel_names; throws c10::Error listing the channels if absent.
  int64_t channel_index(const std::string& name) const;
  /// The [H, W] plane of channel `name` (a view of pixels).
  torch::Tensor channel(const std::string& name) const;
  bool has_channel(const std::string& name) const;
  /// [H, W, 3] float32 contiguous: the R, G, B planes, or a grey Y plane repeated. Throws c10::Error naming
  /// `where` if the file has neither.
  torch::Tensor rgb(const std::string& where) const;
};

/// Read every channel of a scanline or tiled OpenEXR file (its data window; full resolution channels only;
/// float32 and half; uint channels are rejected). Throws c10::Error naming the path for a missing file, a
/// non-EXR file or corrupt data.
ExrImage read_exr(const std::string& path);

}  // namespace den
