#pragma once
// Binary glTF 2.0 (.glb) export of a fitted SVBRDF: a mesh with the textures any viewer shows
// (glTF's metallic-roughness material), and den's own data carried exactly, so that den reads the file back with
// identical tables. Written through tinygltf (Debian's libtinygltf-dev).
//
// What the file holds (one buffer, the GLB's BIN chunk):
//   scene 0 -> node 0 -> mesh 0, one TRIANGLES primitive:
//     POSITION (VEC3 float, with min/max), NORMAL (VEC3 float, unit), TEXCOORD_0 (VEC2 float, (0, 0) at the
//     top-left of the textures, glTF's convention), indices (SCALAR UNSIGNED_INT), material 0;
//   material 0: pbrMetallicRoughness with baseColorTexture (texture 0, an sRGB 8-bit PNG of base_color) and
//     metallicRoughnessTexture (texture 1, a linear 8-bit PNG: G = roughness, B = metallic), factors 1; with a
//     normal map, normalTexture (texture 2, a linear 8-bit PNG of (n + 1) / 2, tangent space +x right, +y up,
//     +z out of the surface); all textures use sampler 0 (LINEAR / LINEAR_MIPMAP_LINEAR, REPEAT);
//   images: PNG bytes in their own bufferViews (mimeType image/png).
//   den's data, in the vendor extension DEN_svbrdf on the root object, listed in extensionsUsed only (not
//   extensionsRequired: a viewer that does not know it still opens the file):
//     "extensions": { "DEN_svbrdf": {
//        "version": 1,
//        "data": { "bufferView": <index>, "mimeType": "application/json" },
//        "tensors": { "<name>": { "bufferView": <index>, "dtype": "float32" | "float64" | "int32" | "int64",
//                                 "shape": [d0, d1, ...], "byteOrder": "little-endian" }, ... } } }
//     Each tensor's bytes are its C-contiguous (row-major) values, raw little-endian, in a bufferView of their own
//     (byteLength = product of shape x element size, 8-byte aligned in the buffer), read back bit for bit; an
//     empty tensor (a 0 in its shape) has no "bufferView" (glTF forbids empty ones).
//     "data" points at GltfAsset::den as UTF-8 JSON text (nlohmann's dump, shortest round-trip doubles) in a
//     bufferView of its own: held as bytes, not inline, because tinygltf writes an empty array or object as null.
//     "tensors" may be null when there are none, and a 0-d tensor's "shape" null (tinygltf's empty containers).
//     The names and "data" are the caller's schema (den export documents its own: e.g. "basis" [n_s + 1, n_c, C],
//     "weights" [H, W, n_c]).
#include <den/scene/mesh.h>

#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include <cstdint>
#include <map>
#include <string>

namespace den {

/// The name of den's vendor extension (on the glTF root object).
constexpr const char* kDenGltfExtension = "DEN_svbrdf";
/// The version of its schema, written as DEN_svbrdf.version; read_den_glb refuses others.
constexpr int kDenGltfVersion = 1;

struct GltfAsset {
  /// positions [n_v, 3], normals [n_v, 3] (unit), uvs [n_v, 2] float32; triangles [n_t, 3] int32, n_t >= 1,
  /// counter-clockwise front faces (den/scene/mesh.h: glTF's conventions).
  TriangleMesh mesh;
  /// [H, W, 3] float32 or float64, linear; clamped to [0, 1], written as sRGB 8-bit (glTF's baseColorTexture is
  /// sRGB-encoded). Row 0 is the top of the image (uv v = 0).
  torch::Tensor base_color;
  /// [H', W', 3] float, linear in [0, 1] (clamped), glTF's channels: R unused (occlusion), G roughness
  /// (= sqrt(GGX alpha)), B metallic. Written as linear 8-bit.
  torch::Tensor metallic_roughness;
  /// Optional [H'', W'', 3] float unit tangent-space normals (+x right, +y up in the image, +z out of the
  /// surface: DiLiGenT's normals on a quad_mesh), written as (n + 1) / 2 linear 8-bit; undefined: none.
  torch::Tensor normal_texture;
  /// den's own data (its schema is the caller's), stored as the JSON text DEN_svbrdf.data points at, and
  /// read back equal (operator==, types included). Numbers must be finite (JSON has no NaN: refused).
  nlohmann::json den = nlohmann::json::object();
  /// den's tensors by name (non-empty names): float32, float64, int32 or int64, on the CPU, finite; stored
  /// exactly. read_den_glb returns them contiguous, with the written dtype and shape.
  std::map<std::string, torch::Tensor> den_tensors;
};

/// Write `asset` as a binary glTF file. Everything is checked before anything is written, and the file is
/// written to temporary_path(path), checked (its length against the GLB header) and renamed into place, so
/// `path` is either the whole new file or untouched, and no temporary is left behind. Throws c10::Error naming
/// the path and the field for: a mesh of wrong shapes or dtypes, an index out of range, non-unit normals,
/// NaN or Inf in any tensor (mesh, textures or den tensors), an unsupported dtype, a JSON value that cannot be
/// stored, a file that cannot be written.
void write_glb(const std::string& path, const GltfAsset& asset);

/// Read a file written by write_glb: the mesh (load_gltf), den's JSON and tensors bit for bit. The textures
/// are not decoded (base_color, metallic_roughness and normal_texture are left undefined). Throws c10::Error
/// naming the file and the field (e.g. "extensions.DEN_svbrdf.tensors.basis.shape") when the file is not a
/// GLB, has no DEN_svbrdf extension, another schema version, or malformed den data (a bufferView out of
/// range, a byte length that does not match the shape and dtype, an unknown dtype).
GltfAsset read_den_glb(const std::string& path);

/// A flat quad for a normal-map capture (DiLiGenT): an image of height x width pixels becomes the rectangle
/// z = 0, x in [-w/2, w/2], y in [-h/2, h/2] with w = width * pixel_size, h = height * pixel_size (so one pixel
/// is pixel_size units; the default makes the longer side 1 unit), centred at the origin, facing +z (normals
/// (0, 0, 1): DiLiGenT's camera looks down -z with x right, y up). uv covers the image: (0, 0) at the top-left
/// pixel corner (-w/2, +h/2), (1, 1) at the bottom-right one, so texel (row r, column c) of a texture of the
/// image's size lands on pixel (r, c). 4 vertices, 2 counter-clockwise triangles. pixel_size <= 0: the default
/// 1 / max(height, width).
TriangleMesh quad_mesh(int64_t height, int64_t width, double pixel_size = 0.0);

}  // namespace den
