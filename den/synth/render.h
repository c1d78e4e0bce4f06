#pragma once
// The renderer of den synth: direct lighting from the view's one light on a mesh whose SVBRDF is the layout's
// blend of the materials (DESIGN.md 3, 9). Per primary ray (pinhole, from the camera centre through a
// sub-pixel point), at the closest hit x:
//   L_o = sum_k w_k(uv) f_k(i, o) * E * max(i.n, 0) * V,
// with n the interpolated shading normal (vertex normals and the hit's barycentrics, renormalised), uv the
// interpolated TEXCOORD_0 (the weights w_k(uv) are the material texture's bilinear lookup,
// den/synth/material_texture.h), o = towards the camera, i = towards the light, E = intensity / r^2 (point and
// co-located lights; r the light-to-point distance) or intensity (directional), V in {0, 1} the light's
// visibility from x (RayScene::visible_points with the geometric normal as the offset direction; exactly 1 for a
// co-located light, whose segment to x is the primary ray itself). A hit on a triangle's back face (geometric
// normal facing away from the camera), a light behind the geometric face, and a miss contribute 0.
// Units: radiance in the units of the light's intensity (images of a unit-intensity light are per unit
// intensity); positions in the mesh's units.
#include <den/scene/mesh.h>
#include <den/scene/ray_scene.h>
#include <den/synth/material_texture.h>
#include <den/synth/materials.h>
#include <den/synth/rig.h>

#include <torch/torch.h>

#include <vector>

namespace den {

/// A mesh, its ray-query structure, its materials and their layout: everything a view's render reads.
class SynthScene {
 public:
  /// Throws c10::Error if materials is empty or its size differs from texture.n_materials().
  SynthScene(TriangleMesh mesh, std::vector<SynthMaterial> materials, MaterialTexture texture);

  const TriangleMesh& mesh() const { return mesh_; }
  const RayScene& rays() const { return rays_; }
  const std::vector<SynthMaterial>& materials() const { return materials_; }
  const MaterialTexture& texture() const { return texture_; }

 private:
  TriangleMesh mesh_;
  RayScene rays_;
  std::vector<SynthMaterial> materials_;
  MaterialTexture texture_;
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
};

/// Check the fields' ranges; throws c10::Error naming the field.
void check_render_options(const RenderOptions& options);

struct ViewImage {
  torch::Tensor radiance;  ///< [H, W, 3] float32, linear, for the view's light intensity as given
  torch::Tensor coverage;  ///< [H, W] float32 in [0, 1]: fraction of a pixel's rays that hit a front face
};

/// Render one view (camera and light as in RigView; any LightType). Parallel over chunks of rays
/// (at::parallel_for); each chunk evaluates the BRDFs batched per material, only where that material's weight
/// is above 1e-9 (a smaller weight changes the value by less than float32's resolution of 1e-7 relative).
ViewImage render_view(const SynthScene& scene, const RigView& view, const RenderOptions& options = {});

/// The shading step alone: outgoing radiance [k, 3] float64 along rays origins + t directions ([k, 3], any
/// floating dtype; directions unit) towards their origins, 0 for misses and back faces; `front` [k] bool, if
/// given, receives whether each ray hit a front face.
torch::Tensor shade_rays(const SynthScene& scene, const torch::Tensor& origins, const torch::Tensor& directions,
                         const SceneLight& light, double shadow_offset = 1e-4, torch::Tensor* front = nullptr);

}  // namespace den
