#pragma once
// The mesh's UV atlas as a grid of surface points (docs/design.md 9): a texel is covered when its centre lies inside
// a triangle's UV footprint; its world position and normal come from barycentric interpolation of that triangle.
#include <den/scene/mesh.h>

namespace den {

/// The covered texels of a size x size texture. Texel (row, col) has its centre at
/// uv = ((col + 0.5) / size, (row + 0.5) / size): row 0 is v = 0, the top of the image, as glTF's UVs are.
struct TextureAtlas {
  int64_t size = 0;
  torch::Tensor texel;     ///< [n_p] int64 row * size + col, increasing (each covered texel once)
  torch::Tensor position;  ///< [n_p, 3] float32 world position
  torch::Tensor normal;    ///< [n_p, 3] float32 unit shading normal (interpolated vertex normals, renormalised)
  torch::Tensor geometric_normal;  ///< [n_p, 3] float32 unit face normal of the covering triangle
  torch::Tensor triangle;  ///< [n_p] int64 index of the covering triangle
  torch::Tensor barycentric;  ///< [n_p, 3] float32 weights of the triangle's three vertices
  int64_t overlapping = 0;    ///< texels whose centres more than one triangle covers (mirrored UVs, overlapping
                              ///< charts): reported, since such a texel then stands for two surface points

  int64_t n_p() const { return texel.size(0); }
};

/// Rasterise the UV atlas at size x size (1 <= size <= 32768). Where triangles overlap in UV space, the first
/// triangle in index order keeps the texel (the count of texels claimed more than once is in `overlapping`).
/// A texel centre on an edge shared by two triangles belongs to exactly one of them (a fixed tie rule on the
/// UVs snapped to 1/256 texel). UVs wrap as under glTF's default REPEAT sampler (v in [1, 2] lands on the same
/// texels as v - 1; a triangle across u = 1 continues at u = 0). Triangles with zero UV area are skipped; one
/// spanning more than 16 in u or v is an error. Throws c10::Error if no texel is covered or the mesh is malformed.
TextureAtlas rasterise_atlas(const TriangleMesh& mesh, int64_t size);

}  // namespace den
