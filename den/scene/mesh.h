#pragma once
// Triangle meshes from glTF 2.0 (.gltf with its buffers, or .glb) through tinygltf (Debian's libtinygltf-dev):
// every triangle primitive of every mesh in the default scene (or all root nodes if none is marked), with the
// node transforms applied, in one world-space vertex list.
#include <torch/torch.h>

#include <cstdint>
#include <string>

namespace den {

/// One mesh in world space. glTF's conventions are kept: right-handed, +y up, counter-clockwise front faces,
/// TEXCOORD_0 with (0, 0) at the top-left of the texture image (u right, v down).
struct TriangleMesh {
  torch::Tensor positions;  ///< [n_v, 3] float32, world space (node matrices / TRS applied)
  torch::Tensor normals;    ///< [n_v, 3] float32 unit: the file's NORMAL (transformed by the inverse transpose),
                            ///< or area-weighted vertex normals computed where a primitive has none
  torch::Tensor uvs;        ///< [n_v, 2] float32 TEXCOORD_0
  torch::Tensor triangles;  ///< [n_t, 3] int32 vertex indices (front face counter-clockwise)
  std::string source;       ///< the file it came from, for messages

  int64_t n_vertices() const { return positions.size(0); }
  int64_t n_triangles() const { return triangles.size(0); }
};

/// Load every triangle primitive (mode TRIANGLES; strips and fans are converted; points and lines are skipped)
/// of `path`. Each primitive contributes the vertices its triangles use, in the file's order; a node transform
/// with a negative determinant has its triangles' winding reversed, so front faces stay counter-clockwise.
/// Images are not decoded; skins and morph targets are ignored (the bind pose). Throws c10::Error naming the
/// file and what is wrong: unreadable or malformed glTF, no triangle primitive, a primitive without TEXCOORD_0
/// (naming the mesh and primitive), an index out of range, non-finite positions, normals or UVs, a singular node
/// transform, a required geometry-compression extension (Draco, meshopt).
TriangleMesh load_gltf(const std::string& path);

/// Axis-aligned bounds: [2, 3] float32 (min row, max row).
torch::Tensor mesh_bounds(const TriangleMesh& mesh);

}  // namespace den
