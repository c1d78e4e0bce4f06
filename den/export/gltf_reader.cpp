// read_den_glb: the GLB container read directly (its JSON chunk parsed with nlohmann, so den's data comes back
// exactly as written; tensors copied from the BIN chunk), the mesh through load_gltf; and quad_mesh.
#include <den/export/gltf_writer.h>

#include <den/io/json_fields.h>

#include <algorithm>
#include <cstring>
#include <fstream>
#include <iterator>
#include <vector>

namespace den {
namespace {

constexpr uint32_t kChunkJson = 0x4E4F534A;  // "JSON"
constexpr uint32_t kChunkBin = 0x004E4942;   // "BIN\0"

uint32_t u32(const std::vector<uint8_t>& bytes, size_t at) {
  uint32_t v;
  std::memcpy(&v, bytes.data() + at, 4);
  return v;  // GLB is little-endian, as the hosts den runs on
}

struct Glb {
  nlohmann::json json;
  const uint8_t* bin = nullptr;
  size_t bin_size = 0;
  std::vector<uint8_t> bytes;
};

void read_container(const std::string& path, Glb* glb) {
  std::ifstream in(path, std::ios::binary);
  TORCH_CHECK(in.good(), path, ": cannot open the file");
  glb->bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  const auto& b = glb->bytes;
  TORCH_CHECK(b.size() >= 20 && std::memcmp(b.data(), "glTF", 4) == 0, path,
              ": not a binary glTF file (no 'glTF' magic); expected a .glb written by den export");
  TORCH_CHECK(u32(b, 4) == 2, path, ": GLB version ", u32(b, 4), "; expected 2");
  TORCH_CHECK(u32(b, 8) == b.size(), path, ": the GLB header says ", u32(b, 8), " bytes but the file has ", b.size(),
              " (truncated?)");
  const size_t json_size = u32(b, 12);
  TORCH_CHECK(u32(b, 16) == kChunkJson && 20 + json_size <= b.size(), path,
              ": the first GLB chunk is not a JSON chunk within the file");
  try {
    glb->json = nlohmann::json::parse(b.begin() + 20, b.begin() + 20 + static_cast<std::ptrdiff_t>(json_size));
  } catch (const nlohmann::json::exception& e) {
    TORCH_CHECK(false, path, ": the GLB's JSON chunk is not valid JSON: ", e.what());
  }
  const size_t at = 20 + json_size;
  if (at + 8 <= b.size()) {
    const size_t bin_size = u32(b, at);
    TORCH_CHECK(u32(b, at + 4) == kChunkBin && at + 8 + bin_size <= b.size(), path,
                ": the second GLB chunk is not a BIN chunk within the file");
    glb->bin = b.data() + at + 8;
    glb->bin_size = bin_size;
  }
}

struct Bytes {
  const uint8_t* data = nullptr;
  size_t size = 0;
};

// The bytes of the bufferView `field` names (an index), which must lie in the GLB's BIN chunk.
Bytes view_bytes(const Glb& glb, const JsonField& root, const JsonField& field) {
  const int64_t index = field.integer(0);
  const JsonField views = root["bufferViews"];
  if (static_cast<size_t>(index) >= views.size())
    field.fail("bufferView " + std::to_string(index) + " out of range (the file has " +
               std::to_string(views.size()) + ")");
  const JsonField view = views[static_cast<size_t>(index)];
  const int64_t buffer = view["buffer"].integer(0);
  if (buffer != 0 || root["buffers"][0].has("uri"))
    view["buffer"].fail("expected buffer 0, the GLB's BIN chunk");
  const int64_t offset = view.has("byteOffset") ? view["byteOffset"].integer(0) : 0;
  const int64_t length = view["byteLength"].integer(0);
  if (glb.bin == nullptr || static_cast<size_t>(offset + length) > glb.bin_size)
    view.fail("bytes [" + std::to_string(offset) + ", " + std::to_string(offset + length) +
              ") lie outside the BIN chunk of " + std::to_string(glb.bin_size) + " bytes");
  return {glb.bin + offset, static_cast<size_t>(length)};
}

torch::Tensor read_tensor(const Glb& glb, const JsonField& root, const JsonField& entry) {
  static const std::vector<std::string> kNames = {"float32", "float64", "int32", "int64"};
  static const torch::ScalarType kTypes[] = {torch::kFloat32, torch::kFloat64, torch::kInt32, torch::kInt64};
  const auto dtype = kTypes[entry["dtype"].choice(kNames)];
  if (entry.has("byteOrder") && entry["byteOrder"].string() != "little-endian")
    entry["byteOrder"].fail("expected \"little-endian\"");
  std::vector<int64_t> shape;
  if (entry.has("shape") && !entry["shape"].value().is_null()) {
    const JsonField s = entry["shape"];
    for (size_t d = 0; d < s.size(); ++d) shape.push_back(s[d].integer(0));
  }
  auto t = torch::empty(shape, torch::TensorOptions().dtype(dtype));
  if (t.numel() == 0 && !entry.has("bufferView")) return t;  // empty tensors have no bufferView
  const Bytes bytes = view_bytes(glb, root, entry["bufferView"]);
  const size_t expected = static_cast<size_t>(t.numel() * t.element_size());
  if (bytes.size != expected)
    entry["bufferView"].fail("byteLength " + std::to_string(bytes.size) + " does not match shape " +
                             entry["shape"].value().dump() + " of " + kNames[entry["dtype"].choice(kNames)] +
                             " (expected " + std::to_string(expected) + " bytes)");
  if (expected > 0) std::memcpy(t.data_ptr(), bytes.data, expected);
  return t;
}

}  // namespace

GltfAsset read_den_glb(const std::string& path) {
  Glb glb;
  read_container(path, &glb);
  const JsonField root(glb.json, path, "");
  TORCH_CHECK(root.has("extensions") && root["extensions"].has(kDenGltfExtension), path, ": extensions.",
              kDenGltfExtension, ": missing: the file holds no den data (expected a .glb written by den export)");
  const JsonField ext = root["extensions"][kDenGltfExtension];
  const int64_t version = ext["version"].integer(0);
  if (version != kDenGltfVersion)
    ext["version"].fail("schema version " + std::to_string(version) + "; this den reads version " +
                        std::to_string(kDenGltfVersion));

  GltfAsset asset;
  const JsonField data = ext["data"];
  if (data["mimeType"].string() != "application/json") data["mimeType"].fail("expected \"application/json\"");
  const Bytes text = view_bytes(glb, root, data["bufferView"]);
  try {
    asset.den = nlohmann::json::parse(text.data, text.data + text.size);
  } catch (const nlohmann::json::exception& e) {
    data["bufferView"].fail(std::string("not valid JSON: ") + e.what());
  }
  if (ext.has("tensors") && !ext["tensors"].value().is_null()) {
    const JsonField tensors = ext["tensors"];
    if (!tensors.value().is_object()) tensors.fail("expected an object of tensors by name, got " + tensors.value().dump());
    for (const auto& item : tensors.value().items())
      asset.den_tensors[item.key()] = read_tensor(glb, root, tensors[item.key()]);
  }
  asset.mesh = load_gltf(path);
  return asset;
}

TriangleMesh quad_mesh(int64_t height, int64_t width, double pixel_size) {
  TORCH_CHECK(height >= 1 && width >= 1, "quad_mesh: the image size must be >= 1 x 1, got ", height, " x ", width);
  if (!(pixel_size > 0.0)) pixel_size = 1.0 / static_cast<double>(std::max(height, width));
  const auto hw = static_cast<float>(0.5 * pixel_size * static_cast<double>(width));
  const auto hh = static_cast<float>(0.5 * pixel_size * static_cast<double>(height));
  TriangleMesh m;
  // Top-left, top-right, bottom-right, bottom-left (seen from +z, y up).
  m.positions = torch::tensor({-hw, hh, 0.0f, hw, hh, 0.0f, hw, -hh, 0.0f, -hw, -hh, 0.0f}).reshape({4, 3});
  m.normals = torch::tensor({0.0f, 0.0f, 1.0f}).repeat({4, 1});
  m.uvs = torch::tensor({0.0f, 0.0f, 1.0f, 0.0f, 1.0f, 1.0f, 0.0f, 1.0f}).reshape({4, 2});
  m.triangles = torch::tensor({3, 2, 1, 3, 1, 0}, torch::kInt32).reshape({2, 3});
  m.source = "quad_mesh(" + std::to_string(height) + ", " + std::to_string(width) + ")";
  return m;
}

}  // namespace den
