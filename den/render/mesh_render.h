#pragma once
// Direct lighting on a triangle mesh seen through a pinhole camera (docs/design.md 9), for any spatially varying BRDF
// given as a function of the hit: den synth renders its ground-truth materials with it, den relight a fitted
// model. Per primary ray (from the camera centre through a sub-pixel point), at the closest hit x:
//   one light:            L_o = f(x; i, o) E max(i.n, 0) V,
//   an environment map:   L_o = integral of f(x; i, o) L_env(i) V(x, i) max(i.n, 0) d omega_i
//                         (den/render/environment_shading.h: MIS of map and cosine sampling),
// with n the interpolated shading normal (vertex normals and the hit's barycentrics, renormalised), uv the
// interpolated TEXCOORD_0, o = towards the camera, i = towards the light, E = intensity / r^2 (point and
// co-located lights; r the light-to-point distance) or intensity (directional), V in {0, 1} the light's
// visibility from x (an Embree shadow ray offset along the geometric normal; exactly 1 for a co-located light,
// whose segment to x is the primary ray itself). A hit on a triangle's back face (geometric normal facing away
// from the camera), a light behind the geometric face, and a miss contribute 0.
// Units: radiance in the units of the light's intensity (or the map's radiance); positions in the mesh's units.
#include <den/render/environment_map.h>
#include <den/scene/mesh.h>
#include <den/scene/ray_scene.h>
#include <den/scene/scene_description.h>

#include <torch/torch.h>

#include <functional>

namespace den {

/// f(x; i, o) at surface hits: uv [m, 2], positions x [m, 3], and world-space unit vectors wi (towards the
/// light), wo (towards the camera) and the shading normal n, [m, 3] each, all float64. Returns [m, 3] float64 RGB,
/// 1/sr, the cosine not included; 0 where i or o is below n's horizon.
using SurfaceBrdf = std::function<torch::Tensor(const torch::Tensor& uv, const torch::Tensor& x,
                                                const torch::Tensor& wi, const torch::Tensor& wo,
                                                const torch::Tensor& n)>;

/// Optional importance sampling of the surface's BRDF for environment maps (den/render/environment_shading.h's
/// BrdfSampling, at surface hits): directions [m, 3] for hits' uv [m, 2], x, wo, n [m, 3] and uniforms u [m, 3];
/// and the sampler's solid-angle density [m] at directions wi.
struct SurfaceSampling {
  std::function<torch::Tensor(const torch::Tensor& uv, const torch::Tensor& x, const torch::Tensor& wo,
                              const torch::Tensor& n, const torch::Tensor& u)>
      sample;
  std::function<torch::Tensor(const torch::Tensor& uv, const torch::Tensor& x, const torch::Tensor& wi,
                              const torch::Tensor& wo, const torch::Tensor& n)>
      pdf;
};

/// What a render reads: the mesh, its ray-query structure (built over the same mesh) and the surface's BRDF
/// (and, optionally, its sampler: else environment maps use cosine sampling). Holds the mesh and rays by
/// pointer: they must outlive the MeshSurface.
struct MeshSurface {
  const TriangleMesh* mesh = nullptr;
  const RayScene* rays = nullptr;
  SurfaceBrdf brdf;
  SurfaceSampling sampling;
};

struct RenderOptions {
  RenderOptions() = default;
  /// Primary rays per pixel, a perfect square s^2 (1, 4, 9, ...): the centres of an s x s grid of equal
  /// sub-pixel cells (stratified, not jittered, so renders are deterministic), averaged. 1: the pixel centre.
  TORCH_ARG(int64_t, samples_per_pixel) = 4;
  /// Shadow-ray offset, as a fraction of the mesh's bounding-box diagonal (RayScene::visible_points' default).
  TORCH_ARG(double, shadow_offset) = 1e-4;
  /// Rays per parallel task (>= 1).
  TORCH_ARG(int64_t, chunk_rays) = 4096;
  /// Environment maps: light samples per pixel (even, a multiple of 2 samples_per_pixel: each primary ray's hit
  /// takes spp / samples_per_pixel of them, half from the map and half cosine-weighted).
  TORCH_ARG(int64_t, spp) = 64;
  /// Environment maps: the random sequence (each chunk of pixels draws from seed + its index, so a render does
  /// not depend on the number of threads).
  TORCH_ARG(uint64_t, seed) = 0;
};

/// Check the fields' ranges; throws c10::Error naming the field.
void check_render_options(const RenderOptions& options);

struct ViewImage {
  torch::Tensor radiance;  ///< [H, W, 3] float32, linear
  torch::Tensor coverage;  ///< [H, W] float32 in [0, 1]: fraction of a pixel's rays that hit a front face
};

/// Render one view under one light (any LightType). Parallel over chunks of rays (at::parallel_for).
ViewImage render_view(const MeshSurface& surface, const PinholeCamera& camera, const SceneLight& light,
                      const RenderOptions& options = {});

/// Render one view under an environment map, with shadow rays towards every light sample.
ViewImage render_environment(const MeshSurface& surface, const PinholeCamera& camera, const EnvironmentMap& map,
                             const RenderOptions& options = {});

/// The surface under each pixel's centre: `front` [H, W] bool where the centre ray hits a front face, `uv`
/// [H, W, 2] float64 the hit's interpolated TEXCOORD_0 there (0 elsewhere).
struct PixelSurface {
  torch::Tensor front, uv;
};
PixelSurface pixel_surface(const MeshSurface& surface, const PinholeCamera& camera);

/// The shading step alone: outgoing radiance [k, 3] float64 along rays origins + t directions ([k, 3], any
/// floating dtype; directions unit) towards their origins, 0 for misses and back faces; `front` [k] bool, if
/// given, receives whether each ray hit a front face.
torch::Tensor shade_rays(const MeshSurface& surface, const torch::Tensor& origins, const torch::Tensor& directions,
                         const SceneLight& light, double shadow_offset = 1e-4, torch::Tensor* front = nullptr);

/// An orthonormal tangent frame (t, b) for unit normals n [m, 3] float64 (Duff et al. 2017), for BRDFs that
/// evaluate in the local frame (n = +z); and world vectors w [m, 3] in that frame.
std::pair<torch::Tensor, torch::Tensor> tangent_frame(const torch::Tensor& n);
torch::Tensor to_local(const torch::Tensor& w, const torch::Tensor& t, const torch::Tensor& b, const torch::Tensor& n);

}  // namespace den
