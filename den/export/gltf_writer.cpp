// write_glb: the asset checked whole, laid out in one buffer (geometry, PNG textures encoded in memory with
// libpng, den's tensors), serialised by tinygltf's binary writer to a temporary, checked, renamed into place.
#include <den/export/gltf_writer.h>

#include <den/io/display.h>
#include <den/io/files.h>
#include <den/util/checks.h>

#include <png.h>
#include <tiny_gltf.h>

#include <cmath>
#include <csetjmp>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <vector>

namespace den {
namespace {

// ---- PNG bytes in memory (libpng). The function holding the setjmp keeps only trivially destructible locals:
// a longjmp skips destructors; the output vector belongs to the caller.
struct PngSink {
  std::vector<uint8_t>* bytes = nullptr;
  char message[256] = {0};
};

void on_png_error(png_structp png, png_const_charp message) {
  auto* sink = static_cast<PngSink*>(png_get_error_ptr(png));
  std::snprintf(sink->message, sizeof(sink->message), "%s", message != nullptr ? message : "unknown");
  png_longjmp(png, 1);
}
void on_png_warning(png_structp, png_const_charp) {}
void on_png_write(png_structp png, png_bytep data, png_size_t n) {
  auto* sink = static_cast<PngSink*>(png_get_io_ptr(png));
  sink->bytes->insert(sink->bytes->end(), data, data + n);
}
void on_png_flush(png_structp) {}

bool encode_rgb8(const uint8_t* pixels, int64_t height, int64_t width, png_bytep* rows, PngSink* sink) {
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, sink, on_png_error, on_png_warning);
  if (png == nullptr) return false;
  png_infop info = png_create_info_struct(png);
  if (info == nullptr) {
    png_destroy_write_struct(&png, nullptr);
    return false;
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return false;
  }
  png_set_write_fn(png, sink, on_png_write, on_png_flush);
  png_set_IHDR(png, info, static_cast<png_uint_32>(width), static_cast<png_uint_32>(height), 8, PNG_COLOR_TYPE_RGB,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  for (int64_t r = 0; r < height; ++r) rows[r] = const_cast<png_bytep>(pixels + r * width * 3);
  png_write_image(png, rows);
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  return true;
}

// [H, W, 3] values in [0, 1] (already encoded as they are to be stored) -> PNG bytes, 8 bits per sample.
std::vector<uint8_t> png_bytes(const torch::Tensor& encoded, const std::string& path, const char* field) {
  auto q = (encoded.to(torch::kFloat64).clamp(0.0, 1.0) * 255.0).round().to(torch::kUInt8).contiguous();
  std::vector<uint8_t> bytes;
  std::vector<png_bytep> rows(static_cast<size_t>(q.size(0)));
  PngSink sink;
  sink.bytes = &bytes;
  TORCH_CHECK(encode_rgb8(q.data_ptr<uint8_t>(), q.size(0), q.size(1), rows.data(), &sink), path, ": ", field,
              ": cannot encode the PNG: ", sink.message);
  return bytes;
}

// ---- checks
void check_texture(const torch::Tensor& t, const std::string& path, const char* field) {
  TORCH_CHECK(t.defined() && t.dim() == 3 && t.size(2) == 3 && t.size(0) >= 1 && t.size(1) >= 1 &&
                  t.size(0) <= 0x7fffffff && t.size(1) <= 0x7fffffff,
              path, ": ", field, " has shape ", shape_string(t), "; expected [H, W, 3] with H, W >= 1");
  TORCH_CHECK(t.is_floating_point() && t.device().is_cpu(), path, ": ", field, " is ", t.scalar_type(), " on ",
              t.device(), "; expected a floating CPU tensor");
  TORCH_CHECK(torch::isfinite(t).all().item<bool>(), path, ": ", field, " holds NaN or Inf; expected finite values");
}

void check_mesh(const TriangleMesh& m, const std::string& path) {
  auto check_float = [&](const torch::Tensor& t, const char* field, int64_t cols) {
    TORCH_CHECK(t.defined() && t.dim() == 2 && t.size(1) == cols && t.scalar_type() == torch::kFloat32 &&
                    t.device().is_cpu(),
                path, ": mesh.", field, " is ", shape_string(t), " ", t.defined() ? t.scalar_type() : torch::kFloat32,
                "; expected [n_v, ", cols, "] float32 on the CPU");
    TORCH_CHECK(torch::isfinite(t).all().item<bool>(), path, ": mesh.", field,
                " holds NaN or Inf; expected finite values");
  };
  check_float(m.positions, "positions", 3);
  const int64_t n_v = m.positions.size(0);
  TORCH_CHECK(n_v >= 3, path, ": mesh.positions has ", n_v, " vertices; expected at least 3");
  check_float(m.normals, "normals", 3);
  check_float(m.uvs, "uvs", 2);
  TORCH_CHECK(m.normals.size(0) == n_v && m.uvs.size(0) == n_v, path, ": mesh.normals ", shape_string(m.normals),
              " and mesh.uvs ", shape_string(m.uvs), " must have n_v = ", n_v, " rows, as mesh.positions");
  const double worst = (m.normals.to(torch::kFloat64).norm(2, 1) - 1.0).abs().max().item<double>();
  TORCH_CHECK(worst <= 1e-4, path, ": mesh.normals are not unit vectors (a length is off by ", worst,
              "); expected | |n| - 1 | <= 1e-4");
  const auto& t = m.triangles;
  TORCH_CHECK(t.defined() && t.dim() == 2 && t.size(1) == 3 && t.size(0) >= 1 && t.scalar_type() == torch::kInt32,
              path, ": mesh.triangles is ", shape_string(t), "; expected [n_t, 3] int32 with n_t >= 1");
  TORCH_CHECK(t.min().item<int32_t>() >= 0 && t.max().item<int64_t>() < n_v, path,
              ": mesh.triangles holds a vertex index outside [0, ", n_v, ")");
}

// Per-vertex glTF tangents [n_v, 4] for a normal map: xyz the direction of increasing u (accumulated over the
// vertex's triangles, made orthogonal to the normal), w = +-1 so that cross(normal, xyz) * w points up in the
// texture image (decreasing v), glTF's +Y of tangent space. A vertex whose triangles have no uv extent gets any
// unit vector orthogonal to its normal.
torch::Tensor vertex_tangents(const TriangleMesh& m) {
  auto P = m.positions.to(torch::kFloat64), N = m.normals.to(torch::kFloat64), U = m.uvs.to(torch::kFloat64);
  auto tri = m.triangles.to(torch::kInt64);
  auto p0 = P.index_select(0, tri.select(1, 0)), u0 = U.index_select(0, tri.select(1, 0));
  auto e1 = P.index_select(0, tri.select(1, 1)) - p0, e2 = P.index_select(0, tri.select(1, 2)) - p0;
  auto d1 = U.index_select(0, tri.select(1, 1)) - u0, d2 = U.index_select(0, tri.select(1, 2)) - u0;
  auto det = d1.select(1, 0) * d2.select(1, 1) - d2.select(1, 0) * d1.select(1, 1);
  auto inv = torch::where(det.abs() > 1e-20, 1.0 / det, torch::zeros_like(det)).unsqueeze(1);
  auto dpdu = (e1 * d2.select(1, 1).unsqueeze(1) - e2 * d1.select(1, 1).unsqueeze(1)) * inv;  // [n_t, 3]
  auto dpdv = (e2 * d1.select(1, 0).unsqueeze(1) - e1 * d2.select(1, 0).unsqueeze(1)) * inv;
  auto T = torch::zeros_like(P), B = torch::zeros_like(P);
  for (int k = 0; k < 3; ++k) {
    T.index_add_(0, tri.select(1, k), dpdu);
    B.index_add_(0, tri.select(1, k), dpdv);
  }
  T = T - N * (N * T).sum(1, true);
  // Fallback: the axis least aligned with the normal, made orthogonal to it.
  auto axis = torch::zeros_like(P);
  axis.scatter_(1, N.abs().argmin(1, true), 1.0);
  auto fallback = axis - N * (N * axis).sum(1, true);
  auto small = (T.norm(2, 1, true) < 1e-12 * (1.0 + P.abs().max().item<double>()));
  T = torch::where(small, fallback, T);
  T = T / T.norm(2, 1, true);
  auto W = torch::ones({P.size(0), 1}, torch::kFloat64);
  W = torch::where((torch::linalg_cross(N, T, 1) * -B).sum(1, true) < 0, -W, W);
  return torch::cat({T, W}, 1).to(torch::kFloat32).contiguous();
}

const char* dtype_name(torch::ScalarType s) {
  switch (s) {
    case torch::kFloat32: return "float32";
    case torch::kFloat64: return "float64";
    case torch::kInt32: return "int32";
    case torch::kInt64: return "int64";
    default: return nullptr;
  }
}

// ---- layout of the one buffer
struct BufferBuilder {
  tinygltf::Model& model;
  // Append bytes (8-byte aligned) as a new bufferView; returns its index.
  int view(const void* data, size_t n, int target = 0) {
    auto& buf = model.buffers[0].data;
    buf.resize((buf.size() + 7) / 8 * 8, 0);
    tinygltf::BufferView v;
    v.buffer = 0;
    v.byteOffset = buf.size();
    v.byteLength = n;
    v.target = target;
    const auto* p = static_cast<const uint8_t*>(data);
    buf.insert(buf.end(), p, p + n);
    model.bufferViews.push_back(v);
    return static_cast<int>(model.bufferViews.size()) - 1;
  }
  // A tightly packed accessor over a new bufferView of `t` (contiguous, float32 or int32 [count, components]).
  int accessor(const torch::Tensor& t, int component_type, int type, int target, bool bounds) {
    auto c = t.contiguous();
    tinygltf::Accessor a;
    a.bufferView = view(c.data_ptr(), static_cast<size_t>(c.numel() * c.element_size()), target);
    a.byteOffset = 0;
    a.componentType = component_type;
    a.count = static_cast<size_t>(c.size(0));
    a.type = type;
    if (bounds) {
      auto lo = std::get<0>(c.min(0)).to(torch::kFloat64), hi = std::get<0>(c.max(0)).to(torch::kFloat64);
      a.minValues.assign(lo.data_ptr<double>(), lo.data_ptr<double>() + lo.numel());
      a.maxValues.assign(hi.data_ptr<double>(), hi.data_ptr<double>() + hi.numel());
    }
    model.accessors.push_back(a);
    return static_cast<int>(model.accessors.size()) - 1;
  }
  // A PNG image in a bufferView and a texture of it with sampler 0; returns the texture index.
  int texture(const std::vector<uint8_t>& png, const std::string& name) {
    tinygltf::Image image;
    image.name = name;
    image.mimeType = "image/png";
    image.bufferView = view(png.data(), png.size());
    model.images.push_back(image);
    tinygltf::Texture tex;
    tex.sampler = 0;
    tex.source = static_cast<int>(model.images.size()) - 1;
    model.textures.push_back(tex);
    return static_cast<int>(model.textures.size()) - 1;
  }
};

// The mesh's one triangle primitive (material 0): its attributes' and indices' accessors, appended to the buffer.
tinygltf::Primitive mesh_primitive(BufferBuilder& b, const GltfAsset& asset) {
  tinygltf::Primitive prim;
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  const auto& m = asset.mesh;
  prim.attributes["POSITION"] = b.accessor(m.positions, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3,
                                           TINYGLTF_TARGET_ARRAY_BUFFER, true);
  prim.attributes["NORMAL"] = b.accessor(m.normals, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3,
                                         TINYGLTF_TARGET_ARRAY_BUFFER, false);
  prim.attributes["TEXCOORD_0"] = b.accessor(m.uvs, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC2,
                                             TINYGLTF_TARGET_ARRAY_BUFFER, false);
  if (asset.normal_texture.defined())
    prim.attributes["TANGENT"] = b.accessor(vertex_tangents(m), TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC4,
                                            TINYGLTF_TARGET_ARRAY_BUFFER, false);
  // int32 indices checked >= 0 have the bytes of the same uint32 values.
  prim.indices = b.accessor(m.triangles.reshape({-1, 1}), TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR,
                            TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER, false);
  prim.material = 0;
  return prim;
}

// The metallic-roughness material of the asset's textures (PNGs appended to the buffer), read through the
// model's sampler 0, which this adds.
tinygltf::Material svbrdf_material(BufferBuilder& b, const GltfAsset& asset, const std::string& path) {
  tinygltf::Sampler sampler;
  sampler.magFilter = TINYGLTF_TEXTURE_FILTER_LINEAR;
  sampler.minFilter = TINYGLTF_TEXTURE_FILTER_LINEAR_MIPMAP_LINEAR;
  sampler.wrapS = TINYGLTF_TEXTURE_WRAP_REPEAT;
  sampler.wrapT = TINYGLTF_TEXTURE_WRAP_REPEAT;
  b.model.samplers.push_back(sampler);

  tinygltf::Material material;
  material.name = "den_svbrdf";
  material.pbrMetallicRoughness.baseColorTexture.index =
      b.texture(png_bytes(linear_to_srgb(asset.base_color.to(torch::kFloat64)), path, "base_color"), "base_color");
  material.pbrMetallicRoughness.metallicRoughnessTexture.index =
      b.texture(png_bytes(asset.metallic_roughness, path, "metallic_roughness"), "metallic_roughness");
  material.pbrMetallicRoughness.metallicFactor = 1.0;
  material.pbrMetallicRoughness.roughnessFactor = 1.0;
  if (asset.normal_texture.defined())
    material.normalTexture.index =
        b.texture(png_bytes((asset.normal_texture.to(torch::kFloat64) + 1.0) * 0.5, path, "normal_texture"),
                  "normal_texture");
  return material;
}

// den's extension: its version, den_json as bytes and every den tensor (each appended to the buffer).
tinygltf::Value den_extension(BufferBuilder& b, const GltfAsset& asset, const std::string& path,
                              const std::string& den_json) {
  tinygltf::Value::Object tensors;
  for (const auto& [name, tensor] : asset.den_tensors) {
    auto c = tensor.contiguous();
    tinygltf::Value::Object entry;
    // glTF forbids empty bufferViews: an empty tensor has none.
    if (c.numel() > 0)
      entry["bufferView"] = tinygltf::Value(b.view(c.data_ptr(), static_cast<size_t>(c.numel() * c.element_size())));
    entry["dtype"] = tinygltf::Value(std::string(dtype_name(c.scalar_type())));
    tinygltf::Value::Array shape;
    for (int64_t s : c.sizes()) {
      TORCH_CHECK(s <= INT32_MAX, path, ": den_tensors[\"", name, "\"] has a dimension of ", s,
                  "; expected dimensions < 2^31");
      shape.push_back(tinygltf::Value(static_cast<int>(s)));
    }
    entry["shape"] = tinygltf::Value(std::move(shape));
    entry["byteOrder"] = tinygltf::Value(std::string("little-endian"));
    tensors[name] = tinygltf::Value(std::move(entry));
  }
  tinygltf::Value::Object ext;
  ext["version"] = tinygltf::Value(kDenGltfVersion);
  // The JSON goes in as bytes, not as tinygltf values: tinygltf writes an empty array or object as null.
  tinygltf::Value::Object data;
  data["bufferView"] = tinygltf::Value(b.view(den_json.data(), den_json.size()));
  data["mimeType"] = tinygltf::Value(std::string("application/json"));
  ext["data"] = tinygltf::Value(std::move(data));
  ext["tensors"] = tinygltf::Value(std::move(tensors));
  return tinygltf::Value(std::move(ext));
}

tinygltf::Model build_model(const std::string& path, const GltfAsset& asset, const std::string& den_json) {
  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = "den (glTF export, DEN_svbrdf extension)";
  model.buffers.resize(1);
  BufferBuilder b{model};
  // The buffer's order: the mesh's accessors, the textures, den's tensors, den's JSON.
  tinygltf::Mesh mesh;
  mesh.name = "den_mesh";
  mesh.primitives.push_back(mesh_primitive(b, asset));
  model.materials.push_back(svbrdf_material(b, asset, path));
  model.meshes.push_back(mesh);
  tinygltf::Node node;
  node.mesh = 0;
  model.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes.push_back(0);
  model.scenes.push_back(scene);
  model.defaultScene = 0;

  model.extensions[kDenGltfExtension] = den_extension(b, asset, path, den_json);
  model.extensionsUsed.push_back(kDenGltfExtension);
  // The BIN chunk is padded to 4 bytes; keep the buffer's own length a multiple of 4 as well.
  auto& buf = model.buffers[0].data;
  buf.resize((buf.size() + 3) / 4 * 4, 0);
  // GLB lengths are 32-bit; leave room for the JSON chunk.
  TORCH_CHECK(buf.size() < (size_t{1} << 32) - (size_t{1} << 24), path, ": the asset needs ", buf.size(),
              " bytes of binary data; a GLB holds less than 4 GiB");
  return model;
}

// nlohmann dumps NaN and Inf as null: refuse them, so what is read back is what was given.
void check_json_numbers(const nlohmann::json& j, const std::string& path, const std::string& where) {
  if (j.is_number_float())
    TORCH_CHECK(std::isfinite(j.get<double>()), path, ": ", where, ": expected a finite number, got ", j.get<double>());
  if (j.is_array())
    for (size_t i = 0; i < j.size(); ++i) check_json_numbers(j[i], path, where + "[" + std::to_string(i) + "]");
  if (j.is_object())
    for (const auto& [key, value] : j.items()) check_json_numbers(value, path, where + "." + key);
}

uint32_t read_u32(const uint8_t* p) {
  uint32_t v;
  std::memcpy(&v, p, 4);
  return v;  // little-endian host (x86-64, aarch64)
}

}  // namespace

void write_glb(const std::string& path, const GltfAsset& asset) {
  check_mesh(asset.mesh, path);
  check_texture(asset.base_color, path, "base_color");
  check_texture(asset.metallic_roughness, path, "metallic_roughness");
  if (asset.normal_texture.defined()) check_texture(asset.normal_texture, path, "normal_texture");
  for (const auto& [name, t] : asset.den_tensors) {
    TORCH_CHECK(!name.empty(), path, ": den_tensors holds a tensor with an empty name");
    TORCH_CHECK(t.defined(), path, ": den_tensors[\"", name, "\"] is undefined");
    TORCH_CHECK(dtype_name(t.scalar_type()) != nullptr && t.device().is_cpu(), path, ": den_tensors[\"", name,
                "\"] is ", t.scalar_type(), " on ", t.device(), "; expected float32, float64, int32 or int64 on the CPU");
    if (t.is_floating_point())
      TORCH_CHECK(torch::isfinite(t).all().item<bool>(), path, ": den_tensors[\"", name, "\"] ", shape_string(t),
                  " holds NaN or Inf; expected finite values (NaN is never written)");
  }
  std::string den_json;
  try {
    // NaN and Inf have no JSON form: dump() would write null.
    den_json = asset.den.dump(-1, ' ', false, nlohmann::json::error_handler_t::strict);
  } catch (const nlohmann::json::exception& e) {
    TORCH_CHECK(false, path, ": den: cannot be stored as JSON: ", e.what());
  }
  check_json_numbers(asset.den, path, "den");
  const tinygltf::Model model = build_model(path, asset, den_json);

  const std::string tmp = temporary_path(path);
  try {
    tinygltf::TinyGLTF writer;
    // embedImages, embedBuffers, prettyPrint, writeBinary. tinygltf does not check its stream: the result is
    // checked below.
    const bool ok = writer.WriteGltfSceneToFile(&model, tmp, true, true, false, true);
    std::error_code ec;
    const auto size = std::filesystem::file_size(tmp, ec);
    TORCH_CHECK(ok && !ec, path, ": cannot write the file (", ec ? ec.message() : "tinygltf failed", ")");
    uint8_t header[12] = {0};
    std::ifstream in(tmp, std::ios::binary);
    in.read(reinterpret_cast<char*>(header), 12);
    TORCH_CHECK(in.gcount() == 12 && std::memcmp(header, "glTF", 4) == 0 && read_u32(header + 8) == size, path,
                ": the written file is incomplete (", size, " bytes; the GLB header says ", read_u32(header + 8),
                "): out of space?");
  } catch (...) {
    discard_file(tmp);
    throw;
  }
  commit_file(tmp, path);
}

}  // namespace den
