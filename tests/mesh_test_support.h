#pragma once
// Meshes built in code for tests that need geometry but no file.
#include <den/scene/mesh.h>

#include <cmath>
#include <vector>

namespace den::test {

// A UV sphere of radius 1 at the origin: n_lat rings, n_lon segments, a seam of duplicated vertices, outward
// unit normals, uv (longitude / 2 pi, colatitude / pi); degenerate triangles at the poles are left out.
inline den::TriangleMesh uv_sphere(int64_t n_lat, int64_t n_lon) {
  std::vector<float> p, uv;
  for (int64_t i = 0; i <= n_lat; ++i)
    for (int64_t j = 0; j <= n_lon; ++j) {
      const double theta = M_PI * static_cast<double>(i) / static_cast<double>(n_lat);
      const double phi = 2 * M_PI * static_cast<double>(j) / static_cast<double>(n_lon);
      p.insert(p.end(), {static_cast<float>(std::sin(theta) * std::cos(phi)), static_cast<float>(std::cos(theta)),
                         static_cast<float>(-std::sin(theta) * std::sin(phi))});
      uv.insert(uv.end(), {static_cast<float>(static_cast<double>(j) / static_cast<double>(n_lon)),
                           static_cast<float>(static_cast<double>(i) / static_cast<double>(n_lat))});
    }
  std::vector<int32_t> tri;
  auto id = [&](int64_t i, int64_t j) { return static_cast<int32_t>(i * (n_lon + 1) + j); };
  for (int64_t i = 0; i < n_lat; ++i)
    for (int64_t j = 0; j < n_lon; ++j) {
      // Two triangles per cell; the one with two pole vertices is degenerate at each cap.
      if (i > 0) tri.insert(tri.end(), {id(i, j), id(i + 1, j), id(i, j + 1)});
      if (i + 1 < n_lat) tri.insert(tri.end(), {id(i, j + 1), id(i + 1, j), id(i + 1, j + 1)});
    }
  // Counter-clockwise seen from outside (glTF's front faces): flip any triangle whose normal points inwards.
  for (size_t t = 0; t < tri.size(); t += 3) {
    const float* a = &p[3 * tri[t]];
    const float* b = &p[3 * tri[t + 1]];
    const float* c = &p[3 * tri[t + 2]];
    const double e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    const double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
    if (n[0] * (a[0] + b[0] + c[0]) + n[1] * (a[1] + b[1] + c[1]) + n[2] * (a[2] + b[2] + c[2]) < 0)
      std::swap(tri[t + 1], tri[t + 2]);
  }
  den::TriangleMesh m;
  const auto n_v = static_cast<int64_t>(p.size() / 3);
  m.positions = torch::from_blob(p.data(), {n_v, 3}, torch::kFloat32).clone();
  m.normals = m.positions / m.positions.norm(2, 1, true);
  m.uvs = torch::from_blob(uv.data(), {n_v, 2}, torch::kFloat32).clone();
  m.triangles = torch::from_blob(tri.data(), {static_cast<int64_t>(tri.size() / 3), 3}, torch::kInt32).clone();
  m.source = "uv_sphere";
  return m;
}

}  // namespace den::test
