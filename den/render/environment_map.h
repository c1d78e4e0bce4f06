#pragma once
// A lat-long (equirectangular) environment map: radiance arriving from every direction, for relighting
// (docs/design.md 9). Pixel (row r, column c) of an H x W map (W = 2 H) covers
//   theta in [pi r / H, pi (r + 1) / H] from +y (up, glTF's),  phi in [2 pi c / W, 2 pi (c + 1) / W],
//   direction d(theta, phi) = (sin theta sin phi, cos theta, sin theta cos phi),
// so the map's left edge looks along +z, its centre along -z, row 0 is the sky's zenith. The radiance is
// piecewise constant over pixels (eval reads the pixel a direction falls in), which is exactly what the
// sampler's pdf describes, so estimates are unbiased for the map as stored.
//
// Importance sampling: a pixel is drawn with probability proportional to w = luminance * sin(theta_centre)
// (the solid angle it spans), by the inverse CDF over all pixels in row-major order (one binary search), and
// the direction uniformly in (u, v) within it (the first number's residual inside the pixel's CDF step gives v,
// the second number u); the solid-angle pdf is
//   pdf(d) = p_pixel * H * W / (2 pi^2 sin theta),
// with theta the direction's own (the lat-long Jacobian d omega = 2 pi^2 sin theta du dv).
#include <torch/torch.h>

#include <array>
#include <string>

namespace den {

struct EnvironmentSamples {
  torch::Tensor directions;  ///< [k, 3] float64 unit
  torch::Tensor pdf;         ///< [k] float64, per steradian
  torch::Tensor radiance;    ///< [k, 3] float64: eval(directions)
};

class EnvironmentMap {
 public:
  /// Read a lat-long map: OpenEXR (channels R, G, B, or Y) or Radiance .hdr. Throws c10::Error naming the file
  /// for an unreadable file, a map that is not lat-long (width != 2 height), or NaN, Inf or negative radiance.
  static EnvironmentMap read(const std::string& path);
  /// A map from radiance [H, W, 3] (any floating dtype; checked as read checks files); `source` names it in errors.
  EnvironmentMap(const torch::Tensor& radiance, const std::string& source);
  /// A constant environment of radiance `value` (RGB) at H x 2H.
  static EnvironmentMap constant(const std::array<double, 3>& value, int64_t height = 8);

  /// Radiance from directions [k, 3] (unit, any floating dtype): [k, 3] float64.
  torch::Tensor eval(const torch::Tensor& directions) const;
  /// Solid-angle pdf of `sample` at directions [k, 3]: [k] float64.
  torch::Tensor pdf(const torch::Tensor& directions) const;
  /// Directions for uniform numbers u [k, 2] in [0, 1): importance sampled (see the file comment).
  EnvironmentSamples sample(const torch::Tensor& u) const;

  int64_t height() const { return radiance_.size(0); }
  int64_t width() const { return radiance_.size(1); }
  const torch::Tensor& radiance() const { return radiance_; }  ///< [H, W, 3] float64
  const std::string& source() const { return source_; }

 private:
  torch::Tensor pixel_of(const torch::Tensor& directions) const;  // [k] int64 r * W + c
  torch::Tensor radiance_;  ///< [H, W, 3] float64
  torch::Tensor p_pixel_;   ///< [H * W] float64, sums to 1
  torch::Tensor cdf_;       ///< [H * W] float64, inclusive, last = 1
  std::string source_;
};

}  // namespace den
