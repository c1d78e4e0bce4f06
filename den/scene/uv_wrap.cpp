#include <den/scene/uv_wrap.h>

namespace den {

TriangleMesh wrap_uvs_per_triangle(const TriangleMesh& mesh) {
  auto corners = mesh.triangles.to(torch::kInt64).reshape(-1);                              // [3 n_t]
  auto uv = mesh.uvs.index_select(0, corners).reshape({mesh.n_triangles(), 3, 2});         // [n_t, 3, 2]
  auto shift = torch::floor(uv.to(torch::kFloat64).mean(1, true)).to(uv.scalar_type());   // [n_t, 1, 2]
  if (!shift.ne(0).any().item<bool>()) return mesh;
  TriangleMesh out;
  out.positions = mesh.positions.index_select(0, corners).contiguous();
  out.normals = mesh.normals.index_select(0, corners).contiguous();
  out.uvs = (uv - shift).reshape({-1, 2}).contiguous();
  out.triangles = torch::arange(3 * mesh.n_triangles(), torch::TensorOptions().dtype(mesh.triangles.scalar_type()))
                      .reshape({mesh.n_triangles(), 3});
  out.source = mesh.source;
  return out;
}

}  // namespace den
