#pragma once
// Horizon maps (Max 1988, "Horizon mapping: shadows for bump-mapped surfaces") of a normal-map capture, fitted to
// the cast shadows its training photographs show where the height field of its normals
// (den/scene/normal_map_shadows.h) misses them.
//
// Why: a normal map cannot give the height of a step at an occluding boundary (DiLiGenT's cat: the gap under
// the raised paw is dark under lights from below while its normal faces them), so the integrated height field
// is too flat there and casts too little shadow. A horizon map is the visibility of a height field in the form
// that can be read off the photographs: for a point p and an azimuth sector s about the view axis, a directional
// light of elevation e (above the image plane) in that sector reaches p iff e > h[p, s]. It is geometry, one
// elevation per point and sector (8 per point against the 96 lights of DiLiGenT), never a per-observation
// variable: it predicts the shadows of lights the fit never saw, which is how it is judged (a validation split
// of the training images, train/app/shadow_refine.h).
//
// The fit, per point and sector, with I the photographs and R a first fit's rendering as if every light reached
// the point (V = 1): the training lights of the sector sorted by elevation, every threshold between two of them
// (and below or above all) is scored by the squared error of rendering R with V = [e > threshold], and the best
// replaces the height field's V in that sector only where it lowers that sector's error (against R V_height)
// by more than `min_gain` of it. Elsewhere the height field's V stands. V from a horizon is 0 or 1; its threshold
// sits half-way between the elevations of the last shadowed and the first lit training light.
#include <torch/torch.h>

namespace den {

struct ShadowHorizonOptions {
  ShadowHorizonOptions() = default;
  /// Azimuth sectors about the view axis (equal widths, the first starting at azimuth -pi).
  TORCH_ARG(int64_t, sectors) = 8;
  /// A sector's horizon replaces the height field's V only where it removes more than this share of the
  /// sector's squared error: a shadow must be clear in the photographs, not a few dark pixels of noise.
  TORCH_ARG(double, min_gain) = 0.3;
};

struct ShadowHorizons {
  /// [n_p, sectors] float64: the horizon elevation in radians, in [-pi, pi] (a light in sector s reaches p iff
  /// its elevation exceeds it) where `set`, else 0 (finite everywhere: den writes no NaN).
  torch::Tensor elevation;
  /// [n_p, sectors] bool: whether the sector has a horizon; where not, the height field's V stands.
  torch::Tensor set;
  int64_t sectors() const { return elevation.size(1); }
  /// Points with a horizon in some sector.
  int64_t points_changed() const;

  /// V [n_p, m] (geometric's dtype) of the directional lights `light_dirs` [m, 3] (unit, towards the light,
  /// camera coordinates, view axis +z): the horizon's 0 or 1 where one is set, `geometric` [n_p, m] elsewhere.
  torch::Tensor visibility(const torch::Tensor& light_dirs, const torch::Tensor& geometric) const;
};

/// Fit horizons to training images: photo I [n_p, m, C], lit_render R [n_p, m, C] (a fit's rendering with
/// V = 1), mask [n_p, m] bool, geometric V [n_p, m], light_dirs [m, 3]. Throws c10::Error naming the argument on
/// shapes that disagree.
ShadowHorizons fit_shadow_horizons(const torch::Tensor& photo, const torch::Tensor& lit_render,
                                   const torch::Tensor& mask, const torch::Tensor& geometric,
                                   const torch::Tensor& light_dirs,
                                   const ShadowHorizonOptions& options = ShadowHorizonOptions());

}  // namespace den
