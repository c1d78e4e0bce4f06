// load_gltf: small glTF files written here (base64 data-URI buffers, and a .glb) with known transforms, index and
// component types, strides, strips and fans, and bad input; then the real models in ../shared/data/gltf.
#include "gltf_test_support.h"
#include "test_support.h"

#include <den/scene/mesh.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

namespace {

using den::test::TempDir;
using nlohmann::json;

const std::string kMeshModels = std::string(DEN_SHARED_DIR) + "/data/gltf/";

#define REQUIRE_MODEL(path) \
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "glTF model not found at " << (path) << ": skipping"

// A unit quad in z = 0 (counter-clockwise seen from +z), its UVs, and how it is stored.
struct QuadGltf {
  std::vector<float> positions{0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};
  std::vector<float> normals{0, 0.6f, 0.8f, 0, 0.6f, 0.8f, 0, 0.6f, 0.8f, 0, 0.6f, 0.8f};
  std::vector<float> uvs{0, 1, 1, 1, 1, 0, 0, 0};
  std::vector<uint32_t> indices{0, 1, 2, 0, 2, 3};
  int index_type = 5123;     // UNSIGNED_BYTE 5121, UNSIGNED_SHORT 5123, UNSIGNED_INT 5125
  int mode = 4;              // TRIANGLES 4, TRIANGLE_STRIP 5, TRIANGLE_FAN 6
  bool with_normals = true, with_uvs = true;
  bool uv_u16 = false;       // TEXCOORD_0 as normalized UNSIGNED_SHORT
  bool interleaved = false;  // POSITION, NORMAL, TEXCOORD_0 in one bufferView with byteStride 32
  json nodes = json::array({{{"mesh", 0}}});
};

template <class T>
void append(std::vector<uint8_t>& bytes, T value) {
  const auto* p = reinterpret_cast<const uint8_t*>(&value);
  bytes.insert(bytes.end(), p, p + sizeof(T));
}

void pad4(std::vector<uint8_t>& bytes, uint8_t fill = 0) {
  while (bytes.size() % 4) bytes.push_back(fill);
}

void append_uv(std::vector<uint8_t>& bytes, const QuadGltf& q, size_t v) {
  for (int k = 0; k < 2; ++k)
    if (q.uv_u16)
      append(bytes, static_cast<uint16_t>(std::lround(q.uvs[2 * v + k] * 65535.0f)));
    else
      append(bytes, q.uvs[2 * v + k]);
}

// The vertex data, returning the [byteOffset, byteStride] of POSITION, NORMAL and TEXCOORD_0's bufferViews.
json vertex_views(const QuadGltf& q, std::vector<uint8_t>& bytes) {
  const size_t n = q.positions.size() / 3;
  json views = json::array();
  if (q.interleaved) {
    for (size_t v = 0; v < n; ++v) {
      for (int k = 0; k < 3; ++k) append(bytes, q.positions[3 * v + k]);
      for (int k = 0; k < 3; ++k) append(bytes, q.normals[3 * v + k]);
      append_uv(bytes, q, v);
      while (bytes.size() % 32) bytes.push_back(0);
    }
    views.push_back({{"buffer", 0}, {"byteOffset", 0}, {"byteLength", 32 * n}, {"byteStride", 32}});
    return views;
  }
  auto view = [&](auto fill) {
    const size_t begin = bytes.size();
    fill();
    views.push_back({{"buffer", 0}, {"byteOffset", begin}, {"byteLength", bytes.size() - begin}});
    pad4(bytes);
  };
  view([&] { for (float f : q.positions) append(bytes, f); });
  view([&] { for (float f : q.normals) append(bytes, f); });
  view([&] { for (size_t v = 0; v < n; ++v) append_uv(bytes, q, v); });
  return views;
}

// The glTF JSON of `q`, its binary buffer in `bytes` (the buffer's uri is left to the caller).
json quad_json(const QuadGltf& q, std::vector<uint8_t>& bytes) {
  json views = vertex_views(q, bytes);
  const size_t n = q.positions.size() / 3;
  const size_t index_begin = bytes.size();
  for (uint32_t i : q.indices) {
    if (q.index_type == 5121) append(bytes, static_cast<uint8_t>(i));
    if (q.index_type == 5123) append(bytes, static_cast<uint16_t>(i));
    if (q.index_type == 5125) append(bytes, i);
  }
  views.push_back({{"buffer", 0}, {"byteOffset", index_begin}, {"byteLength", bytes.size() - index_begin}});
  pad4(bytes);
  auto offset = [&](int k) { return q.interleaved ? 12 * k : 0; };
  auto view = [&](int k) { return q.interleaved ? 0 : k; };
  json accessors = json::array(
      {{{"bufferView", view(0)}, {"byteOffset", offset(0)}, {"componentType", 5126}, {"count", n}, {"type", "VEC3"}},
       {{"bufferView", view(1)}, {"byteOffset", offset(1)}, {"componentType", 5126}, {"count", n}, {"type", "VEC3"}},
       {{"bufferView", view(2)}, {"byteOffset", offset(2)}, {"componentType", q.uv_u16 ? 5123 : 5126},
        {"normalized", q.uv_u16}, {"count", n}, {"type", "VEC2"}},
       {{"bufferView", views.size() - 1}, {"componentType", q.index_type}, {"count", q.indices.size()},
        {"type", "SCALAR"}}});
  json attributes = {{"POSITION", 0}};
  if (q.with_normals) attributes["NORMAL"] = 1;
  if (q.with_uvs) attributes["TEXCOORD_0"] = 2;
  json roots = json::array();
  for (size_t i = 0; i < q.nodes.size(); ++i) {
    bool child = false;
    for (const auto& node : q.nodes)
      if (node.contains("children"))
        for (const auto& c : node["children"]) child = child || c == i;
    if (!child) roots.push_back(i);
  }
  return {{"asset", {{"version", "2.0"}}},
          {"scene", 0},
          {"scenes", {{{"nodes", roots}}}},
          {"nodes", q.nodes},
          {"meshes", {{{"name", "quad"},
                       {"primitives", {{{"attributes", attributes}, {"indices", 3}, {"mode", q.mode}}}}}}},
          {"accessors", accessors},
          {"bufferViews", views},
          {"buffers", {{{"byteLength", bytes.size()}}}}};
}

std::string write_gltf(const TempDir& dir, const QuadGltf& q, const std::string& name = "quad.gltf") {
  std::vector<uint8_t> bytes;
  json j = quad_json(q, bytes);
  j["buffers"][0]["uri"] = "data:application/octet-stream;base64," + den::test::base64_encode(bytes);
  den::test::write_text(dir.file(name), j.dump());
  return dir.file(name);
}

std::string write_glb(const TempDir& dir, const QuadGltf& q) {
  std::vector<uint8_t> bin;
  std::vector<uint8_t> text;
  for (char c : quad_json(q, bin).dump()) text.push_back(static_cast<uint8_t>(c));
  pad4(text, ' ');
  std::vector<uint8_t> file;
  append(file, 0x46546C67u), append(file, 2u), append(file, static_cast<uint32_t>(28 + text.size() + bin.size()));
  append(file, static_cast<uint32_t>(text.size())), append(file, 0x4E4F534Au);
  file.insert(file.end(), text.begin(), text.end());
  append(file, static_cast<uint32_t>(bin.size())), append(file, 0x004E4942u);
  file.insert(file.end(), bin.begin(), bin.end());
  std::ofstream(dir.file("quad.glb"), std::ios::binary).write(reinterpret_cast<const char*>(file.data()),
                                                               static_cast<std::streamsize>(file.size()));
  return dir.file("quad.glb");
}

// load_gltf(path) throws a c10::Error whose message has every part.
void expect_error(const std::string& path, const std::vector<std::string>& parts) {
  try {
    den::load_gltf(path);
    ADD_FAILURE() << "expected a c10::Error for " << path;
  } catch (const c10::Error& e) {
    const std::string msg = e.what_without_backtrace();
    for (const auto& p : parts) EXPECT_NE(msg.find(p), std::string::npos) << "message lacks '" << p << "': " << msg;
  }
}

torch::Tensor rows(std::vector<float> v, int64_t cols) {
  return torch::tensor(v).reshape({-1, cols});
}

// Unit face normals [n_t, 3] from the winding.
torch::Tensor face_normals(const den::TriangleMesh& m) {
  const auto t = m.triangles.to(torch::kLong);
  const auto a = m.positions.index({t.select(1, 0)}), b = m.positions.index({t.select(1, 1)}),
             c = m.positions.index({t.select(1, 2)});
  return torch::nn::functional::normalize(torch::cross(b - a, c - a, 1),
                                          torch::nn::functional::NormalizeFuncOptions().dim(1));
}

void expect_close(const torch::Tensor& a, const torch::Tensor& b, double tol = 1e-6) {
  ASSERT_EQ(a.sizes(), b.sizes());
  EXPECT_TRUE(torch::allclose(a, b, 0, tol)) << a << "\nexpected\n" << b;
}

void expect_same_mesh(const den::TriangleMesh& a, const den::TriangleMesh& b) {
  expect_close(a.positions, b.positions);
  expect_close(a.normals, b.normals);
  expect_close(a.uvs, b.uvs);
  EXPECT_TRUE(torch::equal(a.triangles, b.triangles));
}

TEST(MeshGltf, QuadUnderNodeHierarchy) {
  TempDir dir;
  QuadGltf q;  // parent: translation; child: rotation 90 degrees about x and a non-uniform scale
  q.nodes = json::array({{{"translation", {1, 2, 3}}, {"children", {1}}},
                         {{"rotation", {std::sqrt(0.5), 0, 0, std::sqrt(0.5)}}, {"scale", {2, 3, 4}}, {"mesh", 0}}});
  const auto m = den::load_gltf(write_gltf(dir, q));
  // S p = (2x, 3y, 0); Rx(90) (x, y, z) = (x, -z, y); then + (1, 2, 3).
  expect_close(m.positions, rows({1, 2, 3, 3, 2, 3, 3, 2, 6, 1, 2, 6}, 3), 1e-6);
  // Inverse transpose: R S^-1 (0, 0.6, 0.8) = R (0, 0.2, 0.2) -> (0, -1, 1) / sqrt 2.
  const float h = static_cast<float>(std::sqrt(0.5));
  expect_close(m.normals, rows({0, -h, h}, 3).expand({4, 3}), 1e-6);
  expect_close(m.uvs, rows(q.uvs, 2));
  EXPECT_TRUE(torch::equal(m.triangles, torch::tensor({0, 1, 2, 0, 2, 3}, torch::kInt).reshape({2, 3})));
  expect_close(den::mesh_bounds(m), rows({1, 2, 3, 3, 2, 6}, 3));
  EXPECT_EQ(m.source, dir.file("quad.gltf"));
}

TEST(MeshGltf, MatrixNodeAndMirroringKeepFrontFaces) {
  TempDir dir;
  QuadGltf q;
  q.with_normals = false;  // computed: area-weighted, from the (restored) counter-clockwise winding
  q.nodes = json::array({{{"matrix", {-1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 5, 0, 0, 1}}, {"mesh", 0}}});
  const auto m = den::load_gltf(write_gltf(dir, q));
  expect_close(m.positions, rows({5, 0, 0, 4, 0, 0, 4, 1, 0, 5, 1, 0}, 3));
  expect_close(m.normals, rows({0, 0, 1}, 3).expand({4, 3}));
  expect_close(face_normals(m), rows({0, 0, 1}, 3).expand({2, 3}));
}

TEST(MeshGltf, IndexTypesStrideAndNormalizedUvs) {
  TempDir dir;
  const auto reference = den::load_gltf(write_gltf(dir, QuadGltf(), "reference.gltf"));
  for (int type : {5121, 5123, 5125})
    for (bool interleaved : {false, true})
      for (bool uv_u16 : {false, true}) {
        SCOPED_TRACE("index type " + std::to_string(type) + (interleaved ? ", interleaved" : "") +
                     (uv_u16 ? ", u16 uvs" : ""));
        QuadGltf q;
        q.index_type = type, q.interleaved = interleaved, q.uv_u16 = uv_u16;
        expect_same_mesh(den::load_gltf(write_gltf(dir, q)), reference);
      }
}

TEST(MeshGltf, StripsAndFansBecomeCounterClockwiseTriangles) {
  TempDir dir;
  QuadGltf strip, fan;
  strip.mode = 5, strip.indices = {0, 1, 3, 2};
  fan.mode = 6, fan.indices = {0, 1, 2, 3};
  for (const QuadGltf& q : {strip, fan}) {
    const auto m = den::load_gltf(write_gltf(dir, q));
    ASSERT_EQ(m.n_triangles(), 2);
    expect_close(face_normals(m), rows({0, 0, 1}, 3).expand({2, 3}));
    const auto t = m.triangles.to(torch::kLong);
    const auto area = torch::cross(m.positions.index({t.select(1, 1)}) - m.positions.index({t.select(1, 0)}),
                                   m.positions.index({t.select(1, 2)}) - m.positions.index({t.select(1, 0)}), 1)
                          .norm(2, 1)
                          .sum();
    EXPECT_NEAR(area.item<double>(), 2.0, 1e-6);  // twice the quad's area: the two triangles tile it
  }
}

TEST(MeshGltf, BinaryGlbMatchesGltf) {
  TempDir dir;
  expect_same_mesh(den::load_gltf(write_glb(dir, QuadGltf())), den::load_gltf(write_gltf(dir, QuadGltf())));
}

TEST(MeshGltfErrors, MissingTexcoordNamesMeshAndPrimitive) {
  TempDir dir;
  QuadGltf q;
  q.with_uvs = false;
  const std::string path = write_gltf(dir, q);
  expect_error(path, {path, "mesh 'quad'", "primitive 0", "TEXCOORD_0"});
}

TEST(MeshGltfErrors, IndexOutOfRange) {
  TempDir dir;
  QuadGltf q;
  q.indices = {0, 1, 2, 0, 2, 4};
  const std::string path = write_gltf(dir, q);
  expect_error(path, {path, "mesh 'quad'", "index 4", "out of range [0, 4)"});
}

TEST(MeshGltfErrors, NonFinitePositions) {
  TempDir dir;
  QuadGltf q;
  q.positions[4] = std::nanf("");
  const std::string path = write_gltf(dir, q);
  expect_error(path, {path, "POSITION", "non-finite", "element 1"});
}

TEST(MeshGltfErrors, UnreadableOrMalformedFile) {
  TempDir dir;
  expect_error(dir.file("missing.gltf"), {"cannot read", dir.file("missing.gltf")});
  den::test::write_text(dir.file("bad.gltf"), "{ not json");
  expect_error(dir.file("bad.gltf"), {dir.file("bad.gltf"), "not a valid glTF"});
  QuadGltf points;
  points.mode = 0;
  expect_error(write_gltf(dir, points), {"no triangle primitive"});
}

// ---------------------------------------------------------------------------------------------------------
// The real models (skipped without ../shared).

// The share of triangles whose winding agrees with their vertex normals.
double front_facing_share(const den::TriangleMesh& m) {
  const auto t = m.triangles.to(torch::kLong);
  const auto n = m.normals.index({t.select(1, 0)}) + m.normals.index({t.select(1, 1)}) +
                 m.normals.index({t.select(1, 2)});
  return (face_normals(m).mul(n).sum(1) > 0).to(torch::kDouble).mean().item<double>();
}

void expect_well_formed(const den::TriangleMesh& m) {
  EXPECT_TRUE(torch::isfinite(m.positions).all().item<bool>());
  EXPECT_TRUE(torch::allclose(m.normals.norm(2, 1), torch::ones({m.n_vertices()}), 0, 1e-5));
  EXPECT_EQ(m.uvs.size(0), m.n_vertices());
  EXPECT_EQ(m.triangles.scalar_type(), torch::kInt);
  EXPECT_GE(m.triangles.min().item<int>(), 0);
  EXPECT_LT(m.triangles.max().item<int>(), m.n_vertices());
}

TEST(MeshModels, SuzanneBoxTexturedDuck) {
  struct Case { const char* file; int64_t triangles; double front; };
  for (const Case& c : {Case{"Suzanne/Suzanne.gltf", 3936, 0.99}, Case{"BoxTextured/BoxTextured.gltf", 12, 1.0},
                        Case{"Duck/Duck.gltf", 4212, 0.98}}) {
    SCOPED_TRACE(c.file);
    REQUIRE_MODEL(kMeshModels + c.file);
    const auto m = den::load_gltf(kMeshModels + c.file);
    EXPECT_EQ(m.n_triangles(), c.triangles);
    expect_well_formed(m);
    EXPECT_GE(front_facing_share(m), c.front);
  }
}

TEST(MeshModels, BoxTexturedRootMatrix) {
  REQUIRE_MODEL(kMeshModels + "BoxTextured/BoxTextured.gltf");
  const auto m = den::load_gltf(kMeshModels + "BoxTextured/BoxTextured.gltf");
  expect_close(den::mesh_bounds(m), rows({-0.5, -0.5, -0.5, 0.5, 0.5, 0.5}, 3));
  // Every vertex normal is its face's normal, after the root's rotation.
  const auto t = m.triangles.to(torch::kLong);
  expect_close(m.normals.index({t.select(1, 0)}), face_normals(m), 1e-5);
}

TEST(MeshModels, DamagedHelmetGlbRotation) {
  REQUIRE_MODEL(kMeshModels + "DamagedHelmet/DamagedHelmet.glb");
  const auto m = den::load_gltf(kMeshModels + "DamagedHelmet/DamagedHelmet.glb");
  EXPECT_EQ(m.n_triangles(), 46356 / 3);
  expect_well_formed(m);
  EXPECT_GE(front_facing_share(m), 0.98);
  // The node's rotation is 90 degrees about x: (x, y, z) -> (x, -z, y) of the accessor's min and max.
  expect_close(den::mesh_bounds(m),
               rows({-0.9474586f, -0.9009739f, -1.1871550f, 0.9424954f, 0.9009950f, 0.8128451f}, 3), 1e-5);
}

TEST(MeshModels, BoxWithoutTexcoordIsRejected) {
  REQUIRE_MODEL(kMeshModels + "Box/Box.gltf");
  expect_error(kMeshModels + "Box/Box.gltf", {"Box.gltf", "mesh 'Mesh'", "primitive 0", "TEXCOORD_0"});
}

}  // namespace
