// glTF export (den/export/gltf_writer.h): a written asset reads back bit for bit (den's tensors and JSON, the
// mesh); the file is the glTF the header promises (textures, sampler, indices, extension listed as used only);
// nothing is written on bad input or an unwritable path; read errors name the file and field.
#include <gtest/gtest.h>

#include <den/export/gltf_writer.h>
#include <den/io/display.h>
#include <den/io/png.h>

#include "test_support.h"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>

namespace {

using nlohmann::json;

// A small asset: a 3 x 4 quad, 4 x 5 textures, den data with the awkward JSON cases.
den::GltfAsset small_asset() {
  torch::manual_seed(7);
  den::GltfAsset a;
  a.mesh = den::quad_mesh(3, 4);
  a.base_color = torch::rand({4, 5, 3});
  a.metallic_roughness = torch::rand({4, 5, 3});
  a.den = {{"n_s", 90},
           {"n_c", 2},
           {"f0", {0.04, 0.1}},
           {"fits", {{{"alpha", 0.123456789012345678}, {"error", 1e-300}}, {{"alpha", 1.0}, {"error", 0.5}}}},
           {"empty_array", json::array()},
           {"empty_object", json::object()},
           {"big", int64_t{1} << 60},
           {"negative", -3},
           {"name", "k\u00e4se \"quoted\""},
           {"flag", true}};
  a.den_tensors["basis"] = torch::rand({91, 2, 3}, torch::kFloat64);
  a.den_tensors["weights"] = torch::rand({4, 5, 2});
  a.den_tensors["index"] = torch::arange(7, torch::kInt64) - 3;
  a.den_tensors["labels"] = torch::tensor({1, 2, 3}, torch::kInt32);
  a.den_tensors["scalar"] = torch::tensor(0.25, torch::kFloat64);
  a.den_tensors["none"] = torch::zeros({0, 3});
  return a;
}

struct RawGlb {
  json doc;
  std::vector<uint8_t> bin;
};

uint32_t u32(const std::vector<uint8_t>& b, size_t at) {
  uint32_t v;
  std::memcpy(&v, b.data() + at, 4);
  return v;
}

RawGlb read_raw(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::vector<uint8_t> b((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  RawGlb r;
  const uint32_t n = u32(b, 12);
  r.doc = json::parse(b.begin() + 20, b.begin() + 20 + n);
  r.bin.assign(b.begin() + 28 + n, b.begin() + 28 + n + u32(b, 20 + n));
  return r;
}

void write_raw(const std::string& path, const RawGlb& r) {
  std::string text = r.doc.dump();
  while (text.size() % 4) text += ' ';
  std::vector<uint8_t> bin = r.bin;
  while (bin.size() % 4) bin.push_back(0);
  auto put = [](std::ofstream& out, uint32_t v) { out.write(reinterpret_cast<const char*>(&v), 4); };
  std::ofstream out(path, std::ios::binary);
  out.write("glTF", 4);
  put(out, 2);
  put(out, static_cast<uint32_t>(12 + 8 + text.size() + 8 + bin.size()));
  put(out, static_cast<uint32_t>(text.size()));
  put(out, 0x4E4F534A);
  out.write(text.data(), static_cast<std::streamsize>(text.size()));
  put(out, static_cast<uint32_t>(bin.size()));
  put(out, 0x004E4942);
  out.write(reinterpret_cast<const char*>(bin.data()), static_cast<std::streamsize>(bin.size()));
}

bool same_tensor(const torch::Tensor& a, const torch::Tensor& b) {
  return a.scalar_type() == b.scalar_type() && a.sizes() == b.sizes() &&
         (a.numel() == 0 || std::memcmp(a.contiguous().data_ptr(), b.contiguous().data_ptr(),
                                        static_cast<size_t>(a.numel() * a.element_size())) == 0);
}

}  // namespace

TEST(GltfExport, RoundTripIsBitExact) {
  den::test::TempDir dir("gltf_export");
  const auto path = dir.file("asset.glb");
  const auto a = small_asset();
  den::write_glb(path, a);
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
  const auto b = den::read_den_glb(path);
  EXPECT_EQ(b.den, a.den) << b.den.dump();
  EXPECT_EQ(b.den["fits"][0]["alpha"].get<double>(), 0.123456789012345678);
  EXPECT_TRUE(b.den["empty_array"].is_array());
  EXPECT_TRUE(b.den["empty_object"].is_object());
  ASSERT_EQ(b.den_tensors.size(), a.den_tensors.size());
  for (const auto& [name, t] : a.den_tensors) {
    ASSERT_TRUE(b.den_tensors.count(name)) << name;
    EXPECT_TRUE(same_tensor(b.den_tensors.at(name), t)) << name;
  }
  EXPECT_TRUE(same_tensor(b.mesh.positions, a.mesh.positions));
  EXPECT_TRUE(same_tensor(b.mesh.normals, a.mesh.normals));
  EXPECT_TRUE(same_tensor(b.mesh.uvs, a.mesh.uvs));
  EXPECT_TRUE(same_tensor(b.mesh.triangles, a.mesh.triangles));
  // An asset without tensors and with empty JSON reads back as such.
  auto c = a;
  c.den_tensors.clear();
  c.den = json::object();
  den::write_glb(path, c);
  const auto d = den::read_den_glb(path);
  EXPECT_TRUE(d.den_tensors.empty());
  EXPECT_EQ(d.den, json::object());
}

TEST(GltfExport, FileIsTheDocumentedGltf) {
  den::test::TempDir dir("gltf_export");
  const auto path = dir.file("asset.glb");
  auto a = small_asset();
  a.normal_texture = torch::tensor({0.0f, 0.0f, 1.0f}).repeat({2, 2, 1});
  den::write_glb(path, a);
  // tinygltf (through load_gltf) reads it.
  const auto mesh = den::load_gltf(path);
  EXPECT_EQ(mesh.n_vertices(), 4);
  EXPECT_EQ(mesh.n_triangles(), 2);
  const auto raw = read_raw(path);
  const auto& g = raw.doc;
  EXPECT_EQ(g["asset"]["version"], "2.0");
  EXPECT_EQ(g["extensionsUsed"], json::array({den::kDenGltfExtension}));
  EXPECT_FALSE(g.contains("extensionsRequired"));
  const auto& prim = g["meshes"][0]["primitives"][0];
  EXPECT_EQ(g["accessors"][prim["indices"].get<int>()]["componentType"], 5125);  // UNSIGNED_INT
  const auto& pos = g["accessors"][prim["attributes"]["POSITION"].get<int>()];
  EXPECT_EQ(pos["min"], json::array({-0.5, -0.375, 0.0}));
  EXPECT_EQ(pos["max"], json::array({0.5, 0.375, 0.0}));
  // With a normal map, tangents: +x (increasing u) with w = +1 on the quad (cross(n, t) = +y, image up).
  ASSERT_TRUE(prim["attributes"].contains("TANGENT"));
  const auto& tv = g["bufferViews"][g["accessors"][prim["attributes"]["TANGENT"].get<int>()]["bufferView"].get<int>()];
  auto tangents = torch::empty({4, 4});
  std::memcpy(tangents.data_ptr(), raw.bin.data() + tv.value("byteOffset", 0), 64);
  EXPECT_TRUE(torch::equal(tangents, torch::tensor({1.0f, 0.0f, 0.0f, 1.0f}).repeat({4, 1})));
  EXPECT_EQ(g["samplers"][0]["wrapS"], 10497);
  EXPECT_EQ(g["samplers"][0]["wrapT"], 10497);
  const auto& pbr = g["materials"][0]["pbrMetallicRoughness"];
  ASSERT_TRUE(pbr.contains("baseColorTexture") && pbr.contains("metallicRoughnessTexture"));
  EXPECT_TRUE(g["materials"][0].contains("normalTexture"));
  // The base colour texture is the sRGB encoding of base_color, 8-bit; metallic-roughness is linear.
  auto texture_png = [&](int texture) {
    const auto& view = g["bufferViews"][g["images"][g["textures"][texture]["source"].get<int>()]["bufferView"].get<int>()];
    const auto png = dir.file("texture" + std::to_string(texture) + ".png");
    std::ofstream out(png, std::ios::binary);
    out.write(reinterpret_cast<const char*>(raw.bin.data()) + view.value("byteOffset", 0),
              view["byteLength"].get<std::streamsize>());
    out.close();
    return den::read_png(png).pixels;
  };
  auto base = texture_png(pbr["baseColorTexture"]["index"].get<int>());
  EXPECT_LE((base - den::linear_to_srgb(a.base_color)).abs().max().item<float>(), 0.5f / 255 + 1e-6f);
  auto mr = texture_png(pbr["metallicRoughnessTexture"]["index"].get<int>());
  EXPECT_LE((mr - a.metallic_roughness).abs().max().item<float>(), 0.5f / 255 + 1e-6f);
}

TEST(GltfExport, NothingWrittenOnError) {
  den::test::TempDir dir("gltf_export");
  const auto a = small_asset();
  // The parent is a regular file: the temporary cannot be created.
  den::test::write_text(dir.file("plain"), "x");
  den::test::expect_error_with([&] { den::write_glb(dir.file("plain") + "/out.glb", a); },
                               {"plain/out.glb", "cannot write"});
  den::test::expect_error_with([&] { den::write_glb(dir.file("missing/out.glb"), a); }, {"cannot write"});
  EXPECT_FALSE(std::filesystem::exists(dir.file("missing")));
  // A failed write leaves an existing file as it was, and no temporary.
  const auto path = dir.file("asset.glb");
  den::write_glb(path, a);
  const auto before = std::filesystem::file_size(path);
  auto bad = a;
  bad.base_color = a.base_color.clone();
  bad.base_color[1][2][0] = std::numeric_limits<float>::quiet_NaN();
  den::test::expect_error_with([&] { den::write_glb(path, bad); }, {"asset.glb", "base_color", "NaN"});
  EXPECT_EQ(std::filesystem::file_size(path), before);
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
  EXPECT_EQ(den::read_den_glb(path).den, a.den);
}

TEST(GltfExport, RefusesNonFiniteAndBadInput) {
  den::test::TempDir dir("gltf_export");
  const auto path = dir.file("bad.glb");
  const auto nan = std::numeric_limits<double>::quiet_NaN();
  auto expect_refused = [&](den::GltfAsset a, const std::vector<std::string>& parts) {
    den::test::expect_error_with([&] { den::write_glb(path, a); }, parts);
    EXPECT_FALSE(std::filesystem::exists(path));
    EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
  };
  auto a = small_asset();
  a.den_tensors["basis"] = a.den_tensors["basis"].clone();
  a.den_tensors["basis"][5][1][2] = nan;
  expect_refused(a, {"den_tensors[\"basis\"]", "NaN"});
  a = small_asset();
  a.den_tensors["weights"] = torch::full({2}, std::numeric_limits<float>::infinity());
  expect_refused(a, {"den_tensors[\"weights\"]", "Inf"});
  a = small_asset();
  a.den["fits"][1]["error"] = nan;
  expect_refused(a, {"den.fits[1].error", "finite"});
  a = small_asset();
  a.mesh.positions = a.mesh.positions.clone();
  a.mesh.positions[0][0] = nan;
  expect_refused(a, {"mesh.positions", "NaN"});
  a = small_asset();
  a.mesh.normals = a.mesh.normals * 2;
  expect_refused(a, {"mesh.normals", "unit"});
  a = small_asset();
  a.mesh.triangles = a.mesh.triangles.clone();
  a.mesh.triangles[1][2] = 4;
  expect_refused(a, {"mesh.triangles", "[0, 4)"});
  a = small_asset();
  a.metallic_roughness = torch::rand({4, 5});
  expect_refused(a, {"metallic_roughness", "[H, W, 3]"});
  a = small_asset();
  a.den_tensors["half"] = torch::zeros({2}, torch::kFloat16);
  expect_refused(a, {"den_tensors[\"half\"]", "float32, float64, int32 or int64"});
}

TEST(GltfExport, ReadErrorsNameFileAndField) {
  den::test::TempDir dir("gltf_export");
  const auto path = dir.file("asset.glb");
  den::write_glb(path, small_asset());
  const auto good = read_raw(path);
  const std::string ext = std::string("extensions.") + den::kDenGltfExtension;
  auto expect_read_error = [&](const std::function<void(RawGlb&)>& edit, const std::vector<std::string>& parts) {
    RawGlb r = good;
    edit(r);
    const auto bad = dir.file("bad.glb");
    write_raw(bad, r);
    auto with_file = parts;
    with_file.push_back("bad.glb");
    den::test::expect_error_with([&] { den::read_den_glb(bad); }, with_file);
  };
  expect_read_error([](RawGlb& r) { r.doc.erase("extensions"); }, {ext, "no den data"});
  expect_read_error([](RawGlb& r) { r.doc["extensions"][den::kDenGltfExtension]["version"] = 7; },
                    {ext + ".version", "version 7"});
  expect_read_error([](RawGlb& r) { r.doc["extensions"][den::kDenGltfExtension]["tensors"]["basis"]["shape"] = {91, 2}; },
                    {ext + ".tensors.basis.bufferView", "does not match shape"});
  expect_read_error([](RawGlb& r) { r.doc["extensions"][den::kDenGltfExtension]["tensors"]["basis"]["dtype"] = "half"; },
                    {ext + ".tensors.basis.dtype"});
  expect_read_error([](RawGlb& r) { r.doc["extensions"][den::kDenGltfExtension]["tensors"]["basis"]["bufferView"] = 99; },
                    {ext + ".tensors.basis.bufferView", "out of range"});
  expect_read_error([](RawGlb& r) { r.doc["extensions"][den::kDenGltfExtension]["data"].erase("bufferView"); },
                    {ext + ".data.bufferView", "missing"});
  den::test::write_text(dir.file("text.glb"), "not a glb at all, but long enough");
  den::test::expect_error_with([&] { den::read_den_glb(dir.file("text.glb")); }, {"text.glb", "glTF"});
}

TEST(GltfExport, QuadMeshCoversTheImage) {
  const auto q = den::quad_mesh(30, 60);
  EXPECT_EQ(q.n_vertices(), 4);
  EXPECT_EQ(q.n_triangles(), 2);
  auto bounds = den::mesh_bounds(q);
  EXPECT_TRUE(torch::allclose(bounds, torch::tensor({-0.5f, -0.25f, 0.0f, 0.5f, 0.25f, 0.0f}).reshape({2, 3})));
  // uv (0, 0) at the top-left corner, (1, 1) at the bottom-right.
  EXPECT_TRUE(torch::equal(q.uvs[0], torch::tensor({0.0f, 0.0f})));
  EXPECT_TRUE(torch::equal(q.positions[0], torch::tensor({-0.5f, 0.25f, 0.0f})));
  EXPECT_TRUE(torch::equal(q.uvs[2], torch::tensor({1.0f, 1.0f})));
  EXPECT_TRUE(torch::equal(q.positions[2], torch::tensor({0.5f, -0.25f, 0.0f})));
  // Counter-clockwise seen from +z, the side the normals face.
  for (int64_t t = 0; t < 2; ++t) {
    auto tri = q.triangles[t].to(torch::kInt64);
    auto p0 = q.positions[tri[0]], p1 = q.positions[tri[1]], p2 = q.positions[tri[2]];
    EXPECT_GT(torch::linalg_cross(p1 - p0, p2 - p0, 0)[2].item<float>(), 0.0f);
  }
  EXPECT_TRUE(torch::allclose(den::mesh_bounds(den::quad_mesh(2, 2, 0.5)),
                              torch::tensor({-0.5f, -0.5f, 0.0f, 0.5f, 0.5f, 0.0f}).reshape({2, 3})));
}
