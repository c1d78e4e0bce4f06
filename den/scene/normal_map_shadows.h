#pragma once
// Cast shadows of a normal-map capture (DiLiGenT's directional rig: orthographic camera down -z, lights at
// infinity) predicted from its own geometry: the normals are integrated into a height field
// (den/scene/height_field.h), the height field is triangulated, and shadow rays go from every point towards every
// light through Embree (den/scene/ray_scene.h), the visibility the mesh captures use. Nothing is fitted to the
// photographs: V comes from geometry only, so it predicts the shadows of lights the fit never saw.
//
// What is not exact, and how it is bounded:
//  - the height field is only as good as the integration (a few pixels at occluding boundaries, where the normals
//    cannot tell a step's height), so the ray leaves the surface `offset` pixels along the normal and ignores hits
//    nearer than `tolerance` pixels: a point is not shadowed by the facets around it, which the normals' surface
//    and the triangulated one disagree on;
//  - the boundary of a shadow is soft: V is the fraction of `rays` rays, spread on a cone of half-angle
//    `penumbra_deg` about the light, that reach it. DiLiGenT's LEDs subtend well under a degree, so the cone
//    stands for the uncertainty of the height field more than for the light's size.
#include <den/scene/height_field.h>

namespace den {

struct CastShadowOptions {
  CastShadowOptions() = default;
  TORCH_ARG(NormalIntegrationOptions, integration) = NormalIntegrationOptions();
  /// Ray origins lifted along the normal, in pixels.
  TORCH_ARG(double, offset) = 1.0;
  /// Hits nearer than this along the ray are ignored, in pixels.
  TORCH_ARG(double, tolerance) = 2.0;
  /// Rays per observation (1: the light's direction only; more: a ring on the penumbra cone).
  TORCH_ARG(int64_t, rays) = 4;
  TORCH_ARG(double, penumbra_deg) = 1.0;
};

struct CastShadows {
  torch::Tensor V;                 ///< [n_p, m] float32 in [0, 1]: the fraction of rays that reach the light
  HeightField field;               ///< the integrated heights
  int64_t rays = 0;                ///< shadow rays cast
  double shadowed_fraction = 0;    ///< mean of 1 - V over points and lights facing the point (i.n > 0)
  double seconds = 0;
};

/// Visibility of directional lights `light_dirs` [m, 3] (unit, towards the light, camera coordinates) from the
/// points of a normal map: normals [n_p, 3] unit, pixel_index [n_p] int64 row * width + col (increasing), the
/// image height x width. Throws c10::Error naming the argument for shapes, dtypes or non-finite values.
CastShadows cast_shadows(const torch::Tensor& normals, const torch::Tensor& pixel_index, int64_t height,
                         int64_t width, const torch::Tensor& light_dirs,
                         const CastShadowOptions& options = CastShadowOptions());

}  // namespace den
