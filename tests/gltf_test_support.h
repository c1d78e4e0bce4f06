#pragma once
// Small glTF 2.0 files for tests: a triangle soup (positions, TEXCOORD_0, indices) in one buffer, written as a
// .gltf with a base64 data-URI, so a test states its geometry exactly.
#include <nlohmann/json.hpp>

#include <cstdint>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

namespace den::test {

inline std::string base64_encode(const std::vector<uint8_t>& bytes) {
  static const char* table = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  for (size_t i = 0; i < bytes.size(); i += 3) {
    uint32_t v = static_cast<uint32_t>(bytes[i]) << 16;
    if (i + 1 < bytes.size()) v |= static_cast<uint32_t>(bytes[i + 1]) << 8;
    if (i + 2 < bytes.size()) v |= bytes[i + 2];
    for (size_t k = 0; k < 4; ++k) out += i + k <= bytes.size() ? table[(v >> (18 - 6 * k)) & 63] : '=';
  }
  return out;
}

/// Write `positions` (x, y, z per vertex), `uvs` (u, v per vertex; empty: no TEXCOORD_0) and triangle `indices`
/// (uint32) as one mesh primitive of one root node, to `path`.
inline void write_triangle_gltf(const std::string& path, const std::vector<float>& positions,
                                const std::vector<float>& uvs, const std::vector<uint32_t>& indices) {
  using nlohmann::json;
  std::vector<uint8_t> bytes;
  auto append = [&](const void* data, size_t n) {
    const auto* p = static_cast<const uint8_t*>(data);
    bytes.insert(bytes.end(), p, p + n);
  };
  const size_t n_v = positions.size() / 3;
  append(positions.data(), positions.size() * 4);
  const size_t uv_offset = bytes.size();
  append(uvs.data(), uvs.size() * 4);
  const size_t index_offset = bytes.size();
  append(indices.data(), indices.size() * 4);
  std::vector<float> lo(3, 1e30f), hi(3, -1e30f);
  for (size_t i = 0; i < n_v; ++i)
    for (int d = 0; d < 3; ++d) lo[d] = std::min(lo[d], positions[3 * i + d]), hi[d] = std::max(hi[d], positions[3 * i + d]);
  json views = {{{"buffer", 0}, {"byteOffset", 0}, {"byteLength", positions.size() * 4}},
                {{"buffer", 0}, {"byteOffset", uv_offset}, {"byteLength", std::max<size_t>(uvs.size() * 4, 4)}},
                {{"buffer", 0}, {"byteOffset", index_offset}, {"byteLength", indices.size() * 4}}};
  json accessors = {{{"bufferView", 0}, {"componentType", 5126}, {"count", n_v}, {"type", "VEC3"}, {"min", lo}, {"max", hi}},
                    {{"bufferView", 1}, {"componentType", 5126}, {"count", n_v}, {"type", "VEC2"}},
                    {{"bufferView", 2}, {"componentType", 5125}, {"count", indices.size()}, {"type", "SCALAR"}}};
  json attributes = {{"POSITION", 0}};
  if (!uvs.empty()) attributes["TEXCOORD_0"] = 1;
  json doc = {{"asset", {{"version", "2.0"}}},
              {"scene", 0},
              {"scenes", {{{"nodes", {0}}}}},
              {"nodes", {{{"mesh", 0}}}},
              {"meshes", {{{"name", "soup"}, {"primitives", {{{"attributes", attributes}, {"indices", 2}}}}}}},
              {"accessors", accessors},
              {"bufferViews", views},
              {"buffers", {{{"byteLength", bytes.size()},
                            {"uri", "data:application/octet-stream;base64," + base64_encode(bytes)}}}}};
  std::ofstream(path, std::ios::binary) << doc.dump();
}

}  // namespace den::test
