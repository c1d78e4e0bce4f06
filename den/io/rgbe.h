#pragma once
// Radiance RGBE (.hdr) images (Ward's format, as the HDR environment maps in ../shared/data/envmaps are stored):
// a text header ("#?RADIANCE" or "#?RGBE", FORMAT=32-bit_rle_rgbe, a blank line, then "-Y H +X W"), then H
// scanlines of W pixels (r, g, b, e): value = (channel + 0.5) / 256 * 2^(e - 128), 0 where e = 0. Scanlines are
// flat or run-length encoded per channel (the "new" RLE: 2 2 W_hi W_lo, then four runs of W bytes).
#include <torch/torch.h>

#include <string>

namespace den {

/// Read a .hdr file: [H, W, 3] float32 linear, row 0 the top scanline. Only the standard orientation
/// "-Y H +X W" is accepted. Throws c10::Error naming the file for a missing file, a bad signature or format, an
/// unsupported orientation, or truncated or corrupt pixel data.
torch::Tensor read_rgbe(const std::string& path);

}  // namespace den
