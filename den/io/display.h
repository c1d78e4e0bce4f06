#pragma once
// Pictures for a person: linear values mapped to what a display shows. den's EXRs stay linear (data); every PNG
// den writes for someone to look at (den fit's images/ and contact sheet) is display-referred:
//   shown = linear_to_srgb(clamp(exposure * value, 0, 1)),
// with one exposure per image set (display_exposure: its bright end maps to white), so that a photograph and its
// rendering share one scale and a dark capture (DiLiGenT's linear values of a few percent) does not open black.
// den synth's 16-bit PNGs are not for a person: they are a capture's linear data and stay linear.
#include <torch/torch.h>

#include <vector>

namespace den {

/// The sRGB transfer curve (IEC 61966-2-1): 12.92 v for v <= 0.0031308, else 1.055 v^(1/2.4) - 0.055;
/// elementwise on values in [0, 1] (clamped first). Any floating dtype.
torch::Tensor linear_to_srgb(const torch::Tensor& linear);

/// Its inverse: e / 12.92 for e <= 0.04045, else ((e + 0.055) / 1.055)^2.4.
torch::Tensor srgb_to_linear(const torch::Tensor& encoded);

/// The percentile of an image set's pixel brightness (the largest channel) that display_exposure maps to white.
constexpr double kDisplayPercentile = 99.5;

/// The exposure of a set of linear images ([H, W, C] or [k, C] each): 1 / the kDisplayPercentile-th percentile of
/// the brightest channel over their pixels above zero (zero pixels are background or masked), so that all but
/// the brightest 0.5 % of the set's pixels show unclipped. 1 when no pixel is above zero.
double display_exposure(const std::vector<torch::Tensor>& linear);

/// linear [H, W, C] -> display-referred [H, W, C] float32 in [0, 1]: linear_to_srgb(clamp(exposure * linear)).
torch::Tensor to_display(const torch::Tensor& linear, double exposure);

/// A grid of equally sized tiles [H, W, C] (rows[r][c]), `gap` pixels of `background` between and around them:
/// [rows * (H + gap) + gap, cols * (W + gap) + gap, C] float32. Throws c10::Error for an empty grid, ragged rows
/// or tiles of different shapes.
torch::Tensor contact_sheet(const std::vector<std::vector<torch::Tensor>>& rows, int64_t gap = 4,
                            double background = 1.0);

}  // namespace den
