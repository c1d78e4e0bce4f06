#pragma once
// A scene.json capture gathered into texture-space observations (docs/design.md 2, 9): for every covered texel of the
// mesh's UV atlas and every image, the pixel it projects to (bilinear), the cosines, the irradiance, whether the
// camera sees it (M) and how much of the light reaches it (V), from Embree ray queries against the mesh. What
// comes out is the same Observations every other loader fills: nothing downstream knows it came from a mesh.
#include <den/data/observations.h>
#include <den/scene/atlas.h>
#include <den/scene/scene_description.h>

#include <string>
#include <vector>

namespace den {

struct GatherOptions {
  GatherOptions() = default;
  /// The atlas is texture_size x texture_size texels.
  TORCH_ARG(int64_t, texture_size) = 512;
  /// Ray-traced visibility: camera rays (a depth map per view) decide M; shadow rays from every pixel's hit point
  /// towards the light make a shadow image, sampled bilinearly where the photograph is: V.
  /// Off: every texel facing the camera and inside the image counts as seen and lit (V = 1): only for
  /// measuring what visibility is worth.
  TORCH_ARG(bool, visibility) = true;
  /// Texels with fewer valid observations are left out of the fit and reported (count and texel list).
  TORCH_ARG(int64_t, min_observations) = 4;
  /// Observations with o.n below this are masked: a pixel there spans 1 / (o.n) texel lengths of surface, over
  /// which a measured BRDF can fall tenfold (RGL paper_white, co-located: 0.19 at 70 degrees, 0.004 at 80), so a
  /// point sample of it is no longer the texel's value. 0.3 (72.5 degrees): on den synth's Suzanne the true
  /// materials reproduce the gathered values more closely than at 0.1 (84 degrees), for about a seventh fewer
  /// observations.
  TORCH_ARG(double, min_view_cosine) = 0.3;
  /// Camera visibility: how far, in pixel footprints times (1 + tan theta_o), a footprint pixel's hit may lie off
  /// the texel's tangent plane and still count as the texel's own surface (gather.cpp, footprint_on_surface).
  /// 1: on den synth's Suzanne the true materials reproduce the gathered values more closely than at 3 (which
  /// lets through pixels of other surface close in front of the texel), for a few per cent fewer observations.
  TORCH_ARG(double, depth_tolerance) = 1.0;
};

/// What gathering took and found, for the report and den bench gather.
struct GatherStats {
  int64_t covered_texels = 0;    ///< texels of the atlas
  int64_t overlapping_texels = 0;///< texels more than one triangle covers (their first triangle is used)
  int64_t camera_rays = 0;       ///< closest-hit rays (depth maps)
  int64_t shadow_rays = 0;       ///< occlusion rays towards the lights
  double seconds_atlas = 0, seconds_images = 0, seconds_camera = 0, seconds_light = 0, seconds_total = 0;
};

struct TextureCapture {
  Observations obs;            ///< [n_p, m, ...] of the kept texels (I, P, L, M, V), float32
  TextureAtlas atlas;          ///< the kept texels (same order as obs)
  BrdfOptions brdf;            ///< colocated (P [n_p, m, 1], no Fresnel) when every image's light is co-located
  std::vector<std::string> image_names;
  torch::Tensor dropped_texels;  ///< [k] int64 texel indices with fewer than min_observations valid observations
  GatherStats stats;
};

/// Gather `scene` (its mesh is loaded from scene.mesh). Throws c10::Error naming the file and field for bad input:
/// see read_scene, load_gltf, load_scene_image, and a camera that has part of the mesh at or behind its image
/// plane ("images[j].camera.camera_to_world: 12 mesh vertices lie behind the camera").
TextureCapture gather_scene(const SceneDescription& scene, const GatherOptions& options = {});

}  // namespace den
