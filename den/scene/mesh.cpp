// glTF 2.0 loading through tinygltf: accessors (any stride, integer or float components, sparse), the node
// hierarchy of the default scene (matrix or TRS, normals by the inverse transpose, winding kept counter-clockwise
// under mirroring transforms), strips and fans turned into triangle lists, missing normals computed.
#include <den/scene/mesh.h>

#include <tiny_gltf.h>

#include <array>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <vector>

namespace den {
namespace {

using Mat4 = std::array<double, 16>;  // column-major, as glTF: element (r, c) at [c * 4 + r]
using Mat3 = std::array<double, 9>;   // row-major: element (r, c) at [r * 3 + c]

constexpr Mat4 kIdentity{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};

Mat4 multiply(const Mat4& a, const Mat4& b) {
  Mat4 m{};
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 4; ++r)
      for (int k = 0; k < 4; ++k) m[c * 4 + r] += a[k * 4 + r] * b[c * 4 + k];
  return m;
}

// The node's local matrix: its `matrix`, or T * R * S.
Mat4 local_matrix(const tinygltf::Node& node) {
  if (node.matrix.size() == 16) {
    Mat4 m;
    std::copy(node.matrix.begin(), node.matrix.end(), m.begin());
    return m;
  }
  const auto& t = node.translation;
  const auto& r = node.rotation;
  const auto& s = node.scale;
  const double tx = t.size() == 3 ? t[0] : 0, ty = t.size() == 3 ? t[1] : 0, tz = t.size() == 3 ? t[2] : 0;
  const double sx = s.size() == 3 ? s[0] : 1, sy = s.size() == 3 ? s[1] : 1, sz = s.size() == 3 ? s[2] : 1;
  double x = 0, y = 0, z = 0, w = 1;
  if (r.size() == 4) {
    const double n = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]);
    if (n > 0) x = r[0] / n, y = r[1] / n, z = r[2] / n, w = r[3] / n;
  }
  const double R[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - z * w),     2 * (x * z + y * w),
                       2 * (x * y + z * w),     1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                       2 * (x * z - y * w),     2 * (y * z + x * w),     1 - 2 * (x * x + y * y)};
  const double S[3] = {sx, sy, sz};
  Mat4 m{};
  for (int row = 0; row < 3; ++row)
    for (int col = 0; col < 3; ++col) m[col * 4 + row] = R[row * 3 + col] * S[col];
  m[12] = tx, m[13] = ty, m[14] = tz, m[15] = 1;
  return m;
}

double determinant3(const Mat4& m) {
  auto e = [&](int r, int c) { return m[c * 4 + r]; };
  return e(0, 0) * (e(1, 1) * e(2, 2) - e(1, 2) * e(2, 1)) - e(0, 1) * (e(1, 0) * e(2, 2) - e(1, 2) * e(2, 0)) +
         e(0, 2) * (e(1, 0) * e(2, 1) - e(1, 1) * e(2, 0));
}

// The inverse transpose of m's upper-left 3 x 3: the cofactor matrix over the determinant.
Mat3 normal_matrix(const Mat4& m, double det) {
  auto e = [&](int r, int c) { return m[c * 4 + r]; };
  Mat3 n;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      const int r1 = (r + 1) % 3, r2 = (r + 2) % 3, c1 = (c + 1) % 3, c2 = (c + 2) % 3;
      n[r * 3 + c] = (e(r1, c1) * e(r2, c2) - e(r1, c2) * e(r2, c1)) / det;
    }
  return n;
}

// Where a message points: the file and the primitive.
struct Where {
  const std::string& file;
  std::string primitive;  // "mesh 'name' (index 0), primitive 1"
};

#define DEN_GLTF_CHECK(cond, where, ...) \
  TORCH_CHECK(cond, "load_gltf: ", (where).file, ": ", (where).primitive, ": ", __VA_ARGS__)

// A checked view of an accessor's bytes.
struct AccessorView {
  const tinygltf::Accessor* accessor = nullptr;
  const unsigned char* data = nullptr;  // first element, or nullptr (no bufferView: all zeros)
  size_t stride = 0;
  int components = 0;
  int component_size = 0;
};

AccessorView view_accessor(const tinygltf::Model& model, int index, const Where& where, const char* what) {
  DEN_GLTF_CHECK(index >= 0 && index < static_cast<int>(model.accessors.size()), where, what, " accessor ", index,
                 " does not exist (", model.accessors.size(), " accessors)");
  AccessorView v;
  const auto& a = model.accessors[index];
  v.accessor = &a;
  v.components = tinygltf::GetNumComponentsInType(static_cast<uint32_t>(a.type));
  v.component_size = tinygltf::GetComponentSizeInBytes(static_cast<uint32_t>(a.componentType));
  DEN_GLTF_CHECK(v.components > 0 && v.component_size > 0, where, what, " accessor ", index,
                 " has an unknown type ", a.type, " or component type ", a.componentType);
  if (a.bufferView < 0 || a.count == 0) return v;
  DEN_GLTF_CHECK(a.bufferView < static_cast<int>(model.bufferViews.size()), where, what, " accessor ", index,
                 " points to bufferView ", a.bufferView, " which does not exist");
  const auto& bv = model.bufferViews[a.bufferView];
  DEN_GLTF_CHECK(bv.buffer >= 0 && bv.buffer < static_cast<int>(model.buffers.size()), where, what,
                 " bufferView ", a.bufferView, " points to buffer ", bv.buffer, " which does not exist");
  const auto& buffer = model.buffers[bv.buffer];
  const int stride = a.ByteStride(bv);
  DEN_GLTF_CHECK(stride > 0, where, what, " accessor ", index, " has an invalid byteStride ", bv.byteStride);
  const size_t element = static_cast<size_t>(v.components) * v.component_size;
  const size_t end = a.byteOffset + static_cast<size_t>(stride) * (a.count - 1) + element;
  DEN_GLTF_CHECK(end <= bv.byteLength && bv.byteOffset + bv.byteLength <= buffer.data.size(), where, what,
                 " accessor ", index, " (", a.count, " elements, stride ", stride,
                 ") reads past the end of its bufferView or buffer");
  v.data = buffer.data.data() + bv.byteOffset + a.byteOffset;
  v.stride = static_cast<size_t>(stride);
  return v;
}

// One component as a double; `normalized` maps integers to [0, 1] (unsigned) or [-1, 1] (signed).
double read_component(const unsigned char* p, int component_type, bool normalized) {
  auto get = [&](auto zero, double scale) {
    decltype(zero) value;
    std::memcpy(&value, p, sizeof(value));
    return normalized ? std::max(static_cast<double>(value) / scale, -1.0) : static_cast<double>(value);
  };
  switch (component_type) {
    case TINYGLTF_COMPONENT_TYPE_BYTE: return get(int8_t{}, 127.0);
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return get(uint8_t{}, 255.0);
    case TINYGLTF_COMPONENT_TYPE_SHORT: return get(int16_t{}, 32767.0);
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return get(uint16_t{}, 65535.0);
    case TINYGLTF_COMPONENT_TYPE_INT: return get(int32_t{}, 2147483647.0);
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: return get(uint32_t{}, 4294967295.0);
    case TINYGLTF_COMPONENT_TYPE_FLOAT: return get(float{}, 1.0);
    default: return get(double{}, 1.0);
  }
}

void read_elements(const unsigned char* base, size_t stride, size_t count, int components, int component_type,
                   bool normalized, const std::vector<size_t>* targets, std::vector<double>& out) {
  const int size = tinygltf::GetComponentSizeInBytes(static_cast<uint32_t>(component_type));
  for (size_t i = 0; i < count; ++i) {
    const size_t dst = targets ? (*targets)[i] : i;
    for (int c = 0; c < components; ++c)
      out[dst * components + c] = read_component(base + i * stride + c * size, component_type, normalized);
  }
}

// A sparse accessor's substitutions, applied to `out`.
void apply_sparse(const tinygltf::Model& model, const AccessorView& v, const Where& where, const char* what,
                  std::vector<double>& out) {
  const auto& a = *v.accessor;
  const auto& sp = a.sparse;
  auto bytes = [&](int view, size_t offset, size_t length) {
    DEN_GLTF_CHECK(view >= 0 && view < static_cast<int>(model.bufferViews.size()), where, what,
                   " sparse accessor points to bufferView ", view, " which does not exist");
    const auto& bv = model.bufferViews[view];
    DEN_GLTF_CHECK(bv.buffer >= 0 && bv.buffer < static_cast<int>(model.buffers.size()) &&
                       offset + length <= bv.byteLength &&
                       bv.byteOffset + bv.byteLength <= model.buffers[bv.buffer].data.size(),
                   where, what, " sparse accessor reads past the end of bufferView ", view);
    return model.buffers[bv.buffer].data.data() + bv.byteOffset + offset;
  };
  const size_t n = static_cast<size_t>(sp.count);
  const int index_size = tinygltf::GetComponentSizeInBytes(static_cast<uint32_t>(sp.indices.componentType));
  DEN_GLTF_CHECK(index_size > 0, where, what, " sparse accessor has an invalid index component type");
  std::vector<double> indices(n);
  read_elements(bytes(sp.indices.bufferView, sp.indices.byteOffset, n * index_size), index_size, n, 1,
                sp.indices.componentType, false, nullptr, indices);
  std::vector<size_t> targets(n);
  for (size_t i = 0; i < n; ++i) {
    DEN_GLTF_CHECK(indices[i] < static_cast<double>(a.count), where, what, " sparse index ", indices[i],
                   " is out of range [0, ", a.count, ")");
    targets[i] = static_cast<size_t>(indices[i]);
  }
  const size_t element = static_cast<size_t>(v.components) * v.component_size;
  read_elements(bytes(sp.values.bufferView, sp.values.byteOffset, n * element), element, n, v.components,
                a.componentType, a.normalized, &targets, out);
}

// An accessor's values as doubles, count * components (`components` checked).
std::vector<double> read_accessor(const tinygltf::Model& model, int index, int components, const Where& where,
                                  const char* what) {
  const AccessorView v = view_accessor(model, index, where, what);
  DEN_GLTF_CHECK(v.components == components, where, what, " accessor ", index, " has ", v.components,
                 " components per element, expected ", components);
  const auto& a = *v.accessor;
  std::vector<double> out(a.count * components, 0.0);
  if (v.data)
    read_elements(v.data, v.stride, a.count, components, a.componentType, a.normalized, nullptr, out);
  if (a.sparse.isSparse && a.sparse.count > 0) apply_sparse(model, v, where, what, out);
  for (size_t i = 0; i < out.size(); ++i)
    DEN_GLTF_CHECK(std::isfinite(out[i]), where, what, " has a non-finite value (", out[i], ") at element ",
                   i / components);
  return out;
}

// The primitive's triangles as a list of vertex indices (3 per triangle), strips and fans converted.
std::vector<uint32_t> triangle_list(const tinygltf::Model& model, const tinygltf::Primitive& prim,
                                    size_t n_vertices, const Where& where) {
  std::vector<uint32_t> idx;
  if (prim.indices >= 0) {
    const AccessorView v = view_accessor(model, prim.indices, where, "indices");
    const int type = v.accessor->componentType;
    DEN_GLTF_CHECK(type == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE || type == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT ||
                       type == TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT,
                   where, "indices must be unsigned byte, short or int, got component type ", type);
    for (double i : read_accessor(model, prim.indices, 1, where, "indices")) idx.push_back(static_cast<uint32_t>(i));
  } else {
    for (size_t i = 0; i < n_vertices; ++i) idx.push_back(static_cast<uint32_t>(i));
  }
  for (size_t i = 0; i < idx.size(); ++i)
    DEN_GLTF_CHECK(idx[i] < n_vertices, where, "index ", idx[i], " at position ", i, " is out of range [0, ",
                   n_vertices, ") of its POSITION accessor");
  if (prim.mode == TINYGLTF_MODE_TRIANGLES || prim.mode == -1) {
    DEN_GLTF_CHECK(idx.size() % 3 == 0, where, idx.size(), " indices is not a multiple of 3");
    return idx;
  }
  std::vector<uint32_t> tri;
  for (size_t i = 0; i + 2 < idx.size(); ++i) {
    std::array<uint32_t, 3> t;
    if (prim.mode == TINYGLTF_MODE_TRIANGLE_STRIP)
      t = i % 2 ? std::array<uint32_t, 3>{idx[i + 1], idx[i], idx[i + 2]}
                : std::array<uint32_t, 3>{idx[i], idx[i + 1], idx[i + 2]};
    else
      t = {idx[i + 1], idx[i + 2], idx[0]};
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) continue;  // a strip's restart
    tri.insert(tri.end(), t.begin(), t.end());
  }
  return tri;
}

// The mesh being assembled, in world space.
struct Builder {
  std::vector<float> positions, normals, uvs;
  std::vector<int32_t> triangles;
};

// Area-weighted vertex normals (world space) of triangles `tri` over `pos` (3 per vertex).
std::vector<double> area_normals(const std::vector<double>& pos, const std::vector<uint32_t>& tri) {
  std::vector<double> n(pos.size(), 0.0);
  for (size_t t = 0; t + 2 < tri.size(); t += 3) {
    const double* a = &pos[3 * tri[t]];
    const double* b = &pos[3 * tri[t + 1]];
    const double* c = &pos[3 * tri[t + 2]];
    const double e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    const double e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    const double cr[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                          e1[0] * e2[1] - e1[1] * e2[0]};  // twice the area times the unit normal
    for (int k = 0; k < 3; ++k)
      for (int d = 0; d < 3; ++d) n[3 * tri[t + k] + d] += cr[d];
  }
  return n;
}

// Append the vertices `tri` references (in vertex order: primitives often share one large accessor) and the
// triangles. World-space positions, normals (or none: computed), uvs; a zero file normal falls back to the
// computed one.
void append_vertices(const std::vector<double>& pos, const std::vector<double>& nrm, const std::vector<double>& uv,
                     const std::vector<uint32_t>& tri, const Where& where, Builder& out) {
  const std::vector<double> computed = area_normals(pos, tri);
  const size_t n_v = pos.size() / 3;
  std::vector<int64_t> remap(n_v, -1);
  for (uint32_t i : tri) remap[i] = 0;
  for (size_t i = 0; i < n_v; ++i) {
    if (remap[i] < 0) continue;
    remap[i] = static_cast<int64_t>(out.positions.size() / 3);
    TORCH_CHECK(remap[i] < std::numeric_limits<int32_t>::max(), "load_gltf: ", where.file, ": more than 2^31 vertices");
    const double* n = nrm.empty() ? &computed[3 * i] : &nrm[3 * i];
    double len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    if (!(len > 1e-30) && !nrm.empty()) {
      n = &computed[3 * i];
      len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    }
    for (int d = 0; d < 3; ++d) {
      out.positions.push_back(static_cast<float>(pos[3 * i + d]));
      out.normals.push_back(len > 1e-30 ? static_cast<float>(n[d] / len) : (d == 2 ? 1.0f : 0.0f));
    }
    out.uvs.push_back(static_cast<float>(uv[2 * i]));
    out.uvs.push_back(static_cast<float>(uv[2 * i + 1]));
  }
  for (uint32_t i : tri) out.triangles.push_back(static_cast<int32_t>(remap[i]));
}

// Append one primitive transformed by `world`.
void add_primitive(const tinygltf::Model& model, const tinygltf::Primitive& prim, const Mat4& world,
                   const Where& where, Builder& out) {
  const auto& attr = prim.attributes;
  DEN_GLTF_CHECK(attr.count("POSITION"), where, "no POSITION attribute");
  DEN_GLTF_CHECK(attr.count("TEXCOORD_0"), where, "no TEXCOORD_0 attribute (den needs a UV atlas)");
  std::vector<double> pos = read_accessor(model, attr.at("POSITION"), 3, where, "POSITION");
  const size_t n_v = pos.size() / 3;
  const std::vector<double> uv = read_accessor(model, attr.at("TEXCOORD_0"), 2, where, "TEXCOORD_0");
  DEN_GLTF_CHECK(uv.size() / 2 == n_v, where, "TEXCOORD_0 has ", uv.size() / 2, " elements, POSITION ", n_v);
  std::vector<double> nrm;
  if (attr.count("NORMAL")) {
    nrm = read_accessor(model, attr.at("NORMAL"), 3, where, "NORMAL");
    DEN_GLTF_CHECK(nrm.size() / 3 == n_v, where, "NORMAL has ", nrm.size() / 3, " elements, POSITION ", n_v);
  }
  std::vector<uint32_t> tri = triangle_list(model, prim, n_v, where);
  const double det = determinant3(world);
  DEN_GLTF_CHECK(std::isfinite(det) && std::abs(det) > 1e-30, where, "its node transform is singular");
  const Mat3 nm = normal_matrix(world, det);
  for (size_t i = 0; i < n_v; ++i) {
    double p[3] = {pos[3 * i], pos[3 * i + 1], pos[3 * i + 2]};
    for (int r = 0; r < 3; ++r)
      pos[3 * i + r] = world[r] * p[0] + world[4 + r] * p[1] + world[8 + r] * p[2] + world[12 + r];
    if (nrm.empty()) continue;
    double q[3] = {nrm[3 * i], nrm[3 * i + 1], nrm[3 * i + 2]};
    for (int r = 0; r < 3; ++r) nrm[3 * i + r] = nm[r * 3] * q[0] + nm[r * 3 + 1] * q[1] + nm[r * 3 + 2] * q[2];
  }
  if (det < 0)  // a mirroring transform turns counter-clockwise faces clockwise: restore the winding
    for (size_t t = 0; t + 2 < tri.size(); t += 3) std::swap(tri[t + 1], tri[t + 2]);
  append_vertices(pos, nrm, uv, tri, where, out);
}

std::string primitive_name(const tinygltf::Mesh& mesh, int mesh_index, size_t p) {
  return "mesh '" + mesh.name + "' (index " + std::to_string(mesh_index) + "), primitive " + std::to_string(p);
}

void add_mesh(const tinygltf::Model& model, int mesh_index, const Mat4& world, const std::string& file,
              Builder& out) {
  Where node_where{file, "mesh " + std::to_string(mesh_index)};
  DEN_GLTF_CHECK(mesh_index < static_cast<int>(model.meshes.size()), node_where, "does not exist");
  const auto& mesh = model.meshes[mesh_index];
  for (size_t p = 0; p < mesh.primitives.size(); ++p) {
    const auto& prim = mesh.primitives[p];
    const bool triangles = prim.mode == -1 || prim.mode == TINYGLTF_MODE_TRIANGLES ||
                           prim.mode == TINYGLTF_MODE_TRIANGLE_STRIP || prim.mode == TINYGLTF_MODE_TRIANGLE_FAN;
    if (triangles) add_primitive(model, prim, world, Where{file, primitive_name(mesh, mesh_index, p)}, out);
  }
}

void add_node(const tinygltf::Model& model, int node_index, const Mat4& parent, const std::string& file,
              std::vector<char>& visiting, Builder& out) {
  TORCH_CHECK(node_index >= 0 && node_index < static_cast<int>(model.nodes.size()), "load_gltf: ", file,
              ": node ", node_index, " does not exist");
  TORCH_CHECK(!visiting[node_index], "load_gltf: ", file, ": the node hierarchy has a cycle through node ",
              node_index);
  visiting[node_index] = 1;
  const auto& node = model.nodes[node_index];
  const Mat4 world = multiply(parent, local_matrix(node));
  if (node.mesh >= 0) add_mesh(model, node.mesh, world, file, out);
  for (int child : node.children) add_node(model, child, world, file, visiting, out);
  visiting[node_index] = 0;
}

// The scene's root nodes: the default scene's, the first scene's, or every node nobody has as a child.
std::vector<int> root_nodes(const tinygltf::Model& model) {
  if (model.defaultScene >= 0 && model.defaultScene < static_cast<int>(model.scenes.size()))
    return model.scenes[model.defaultScene].nodes;
  std::vector<char> is_child(model.nodes.size(), 0);
  for (const auto& node : model.nodes)
    for (int c : node.children)
      if (c >= 0 && c < static_cast<int>(is_child.size())) is_child[c] = 1;
  std::vector<int> roots;
  for (size_t i = 0; i < model.nodes.size(); ++i)
    if (!is_child[i]) roots.push_back(static_cast<int>(i));
  return roots;
}

// Images are not decoded: only the geometry is wanted.
bool skip_image(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int,
                void*) {
  return true;
}

tinygltf::Model read_model(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  TORCH_CHECK(in.good() && std::filesystem::is_regular_file(path), "load_gltf: cannot read ", path);
  char magic[4] = {0, 0, 0, 0};
  in.read(magic, 4);
  const bool binary = in.gcount() == 4 && std::memcmp(magic, "glTF", 4) == 0;
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(&skip_image, nullptr);
  tinygltf::Model model;
  std::string err, warn;
  const bool ok = binary ? loader.LoadBinaryFromFile(&model, &err, &warn, path)
                         : loader.LoadASCIIFromFile(&model, &err, &warn, path);
  TORCH_CHECK(ok, "load_gltf: ", path, " is not a valid glTF 2.0 ", binary ? "binary (.glb)" : "JSON (.gltf)",
              " file: ", err.empty() ? warn : err);
  for (const auto& ext : model.extensionsRequired)
    TORCH_CHECK(ext != "KHR_draco_mesh_compression" && ext != "EXT_meshopt_compression", "load_gltf: ", path,
                " requires the extension ", ext, " (compressed geometry), which den does not support");
  return model;
}

torch::Tensor to_tensor(std::vector<float>& v, int64_t cols) {
  return torch::from_blob(v.data(), {static_cast<int64_t>(v.size()) / cols, cols}, torch::kFloat32).clone();
}

}  // namespace

TriangleMesh load_gltf(const std::string& path) {
  const tinygltf::Model model = read_model(path);
  Builder b;
  if (model.nodes.empty()) {
    for (size_t m = 0; m < model.meshes.size(); ++m) add_mesh(model, static_cast<int>(m), kIdentity, path, b);
  } else {
    std::vector<char> visiting(model.nodes.size(), 0);
    for (int root : root_nodes(model)) add_node(model, root, kIdentity, path, visiting, b);
  }
  TORCH_CHECK(!b.triangles.empty(), "load_gltf: ", path, " has no triangle primitive in its scene");
  TriangleMesh mesh;
  mesh.positions = to_tensor(b.positions, 3);
  mesh.normals = to_tensor(b.normals, 3);
  mesh.uvs = to_tensor(b.uvs, 2);
  mesh.triangles = torch::from_blob(b.triangles.data(), {static_cast<int64_t>(b.triangles.size()) / 3, 3},
                                    torch::kInt32)
                       .clone();
  TORCH_CHECK(torch::isfinite(mesh.positions).all().item<bool>(), "load_gltf: ", path,
              ": positions overflow float32 after the node transforms");
  mesh.source = path;
  return mesh;
}

torch::Tensor mesh_bounds(const TriangleMesh& mesh) {
  TORCH_CHECK(mesh.positions.defined() && mesh.positions.dim() == 2 && mesh.positions.size(1) == 3 &&
                  mesh.positions.size(0) > 0,
              "mesh_bounds: positions must be a non-empty [n_v, 3] tensor");
  const auto p = mesh.positions.to(torch::kFloat32);
  return torch::stack({std::get<0>(p.min(0)), std::get<0>(p.max(0))});
}

}  // namespace den
