#pragma once
// The scene of den synth: a mesh whose SVBRDF is the layout's blend of the materials (docs/design.md 3, 9),
// rendered by den/render/mesh_render.h (the renderer den relight uses too):
//   f(x; i, o) = sum_k w_k(uv) f_k(i, o),
// the weights w_k(uv) the material texture's bilinear lookup (den/synth/material_texture.h), each f_k evaluated in
// the shading normal's local frame.
#include <den/render/mesh_render.h>
#include <den/scene/mesh.h>
#include <den/scene/ray_scene.h>
#include <den/synth/material_texture.h>
#include <den/synth/materials.h>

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
  /// The scene as den/render/mesh_render.h's render_view and shade_rays read it (valid while the scene lives).
  /// The BRDFs are evaluated batched per material, only where that material's weight is above 1e-9 (a smaller
  /// weight changes the value by less than float32's resolution of 1e-7 relative).
  MeshSurface surface() const;

 private:
  TriangleMesh mesh_;
  RayScene rays_;
  std::vector<SynthMaterial> materials_;
  MaterialTexture texture_;
};

}  // namespace den
