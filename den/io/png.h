#pragma once
// PNG images as float tensors (libpng, Debian's libpng-dev). Values are linear sample values scaled to [0, 1]
// by the file's sample depth: an 8-bit sample k reads as k / 255, a 16-bit sample as k / 65535. No gamma or
// colour-space conversion is applied (gAMA, sRGB and iCCP chunks are ignored): photometric captures such as
// DiLiGenT store linear values.
#include <torch/torch.h>

#include <cstdint>
#include <string>

namespace den {

/// What the header of a PNG file says, after the expansions read_png applies.
struct PngInfo {
  int64_t height = 0;
  int64_t width = 0;
  /// Channels of the decoded image: 1 grey, 2 grey + alpha, 3 RGB, 4 RGBA. Palette images decode to 3 (or 4 with
  /// a transparency chunk), grey with a transparency chunk to 2.
  int64_t channels = 0;
  /// Sample depth that scales the values: 16 for 16-bit files, else 8 (1-, 2- and 4-bit grey are expanded to the
  /// full 8-bit range, palette entries are 8-bit).
  int bit_depth = 0;
};

struct PngImage {
  torch::Tensor pixels;  ///< [H, W, C] float32 or float64 in [0, 1], contiguous, C as in PngInfo::channels
  int bit_depth = 0;     ///< 8 or 16, as in PngInfo::bit_depth

  int64_t height() const { return pixels.size(0); }
  int64_t width() const { return pixels.size(1); }
  int64_t channels() const { return pixels.size(2); }
};

/// Read only the header. Throws c10::Error naming the path for a missing, unreadable or non-PNG file.
PngInfo read_png_info(const std::string& path);

/// Read a whole PNG (8- or 16-bit; grey, grey + alpha, RGB, RGBA or palette; interlaced or not).
/// `dtype`: float32 or float64 (the scaling is done in that dtype, so float64 holds k / 65535 to double
/// precision). Throws c10::Error naming the path for a missing file, a non-PNG file or corrupt data.
PngImage read_png(const std::string& path, torch::ScalarType dtype = torch::kFloat32);

struct PngWriteOptions {
  PngWriteOptions() = default;
  /// 8 or 16 bits per sample.
  TORCH_ARG(int, bit_depth) = 8;
  /// zlib level 0 (store) to 9 (smallest); 6 is zlib's default trade-off.
  TORCH_ARG(int, compression_level) = 6;
};

/// Write `image` [H, W, C] (C = 1 grey, 2 grey + alpha, 3 RGB, 4 RGBA; any floating dtype, finite) as a PNG:
/// each value is clamped to [0, 1] and rounded to the nearest k / (2^bits - 1), so read_png gives it back to
/// within half a step. The file is written to path + ".tmp" and renamed into place, so a reader never sees a
/// partial file. Throws c10::Error naming the path on bad input or an I/O failure.
void write_png(const std::string& path, const torch::Tensor& image, const PngWriteOptions& options = {});

}  // namespace den
