// UV-atlas rasterisation: coverage by exact integer edge functions on UVs snapped to 1/256 texel (a texel centre
// on a shared edge goes to exactly one of its two triangles), UVs wrapped as glTF's default REPEAT sampler does,
// then barycentric interpolation of the covering triangle from the unsnapped UVs.
#include <den/scene/atlas.h>

#include <den/util/checks.h>

#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace den {
namespace {

constexpr int64_t kSubTexel = 256;   // fixed-point steps per texel
constexpr int64_t kMaxSize = 32768;  // with UV extents <= 16, edge-function products stay below 2^63
constexpr double kMaxExtent = 16.0;

// Twice the signed area of (a, b, p): > 0 when p is left of a -> b in (x right, y down) texel coordinates.
template <class T>
T edge(T ax, T ay, T bx, T by, T px, T py) {
  return (bx - ax) * (py - ay) - (by - ay) * (px - ax);
}

// The tie rule: a point exactly on edge a -> b of a positively oriented triangle belongs to it when the edge
// points down, or right along a row. The reversed edge of the neighbour across it then does not.
bool owns_edge(int64_t dx, int64_t dy) { return dy > 0 || (dy == 0 && dx > 0); }

bool inside(int64_t w, int64_t dx, int64_t dy) { return w > 0 || (w == 0 && owns_edge(dx, dy)); }

struct Claims {
  std::vector<int32_t> owner;   // [size * size] first covering triangle, -1 where none
  std::vector<uint8_t> count;   // [size * size] covering triangles, saturated at 2
  int64_t overlapping = 0;
};

// Mark the texels whose centres triangle t (fixed-point UVs x, y) covers.
void claim_triangle(int32_t t, int64_t x[3], int64_t y[3], int64_t size, Claims& claims) {
  int64_t area = edge(x[0], y[0], x[1], y[1], x[2], y[2]);
  if (area == 0) return;
  if (area < 0) std::swap(x[1], x[2]), std::swap(y[1], y[2]);
  auto first = [&](int64_t lo) { return std::max<int64_t>(0, static_cast<int64_t>(std::ceil((lo - 128.0) / 256))); };
  auto last = [&](int64_t hi) {
    return std::min<int64_t>(size - 1, static_cast<int64_t>(std::floor((hi - 128.0) / 256)));
  };
  const int64_t c0 = first(std::min({x[0], x[1], x[2]})), c1 = last(std::max({x[0], x[1], x[2]}));
  const int64_t r0 = first(std::min({y[0], y[1], y[2]})), r1 = last(std::max({y[0], y[1], y[2]}));
  for (int64_t r = r0; r <= r1; ++r) {
    const int64_t py = r * kSubTexel + kSubTexel / 2;
    for (int64_t c = c0; c <= c1; ++c) {
      const int64_t px = c * kSubTexel + kSubTexel / 2;
      bool in = true;
      for (int e = 0; e < 3 && in; ++e) {
        const int a = e, b = (e + 1) % 3;
        in = inside(edge(x[a], y[a], x[b], y[b], px, py), x[b] - x[a], y[b] - y[a]);
      }
      if (!in) continue;
      const int64_t texel = r * size + c;
      if (claims.owner[texel] < 0) claims.owner[texel] = t;
      if (claims.count[texel] == 1) ++claims.overlapping;
      claims.count[texel] = static_cast<uint8_t>(std::min(2, claims.count[texel] + 1));
    }
  }
}

// The integer UV shifts (du, dv) under which a triangle with UVs in [lo, hi] overlaps the grid [0, 1]^2 (REPEAT
// wrapping): du from -floor(lo_u) down to -floor(lo_u) - floor(hi_u - floor(lo_u)).
struct Shifts {
  int64_t u0, nu, v0, nv;  // first shift and count per axis
};

Shifts wrap_shifts(const double u[3], const double v[3], int64_t t) {
  const double lo_u = std::min({u[0], u[1], u[2]}), hi_u = std::max({u[0], u[1], u[2]});
  const double lo_v = std::min({v[0], v[1], v[2]}), hi_v = std::max({v[0], v[1], v[2]});
  TORCH_CHECK(hi_u - lo_u <= kMaxExtent && hi_v - lo_v <= kMaxExtent, "rasterise_atlas: triangle ", t,
              " spans more than ", kMaxExtent, " in UV: u in [", lo_u, ", ", hi_u, "], v in [", lo_v, ", ", hi_v, "]");
  Shifts s;
  s.u0 = -static_cast<int64_t>(std::floor(lo_u)), s.v0 = -static_cast<int64_t>(std::floor(lo_v));
  s.nu = 1 + static_cast<int64_t>(std::floor(hi_u + s.u0)), s.nv = 1 + static_cast<int64_t>(std::floor(hi_v + s.v0));
  return s;
}

void corner_uvs(const float* uv, const int64_t* tri, int64_t t, double u[3], double v[3]) {
  for (int k = 0; k < 3; ++k) u[k] = uv[2 * tri[3 * t + k]], v[k] = uv[2 * tri[3 * t + k] + 1];
}

// Every triangle in index order (the first keeps a texel), at each of its wrapping shifts.
Claims claim_texels(const float* uv, const int64_t* tri, int64_t n_t, int64_t size) {
  Claims claims;
  claims.owner.assign(static_cast<size_t>(size * size), -1);
  claims.count.assign(static_cast<size_t>(size * size), 0);
  const double scale = static_cast<double>(size * kSubTexel);
  for (int64_t t = 0; t < n_t; ++t) {
    double u[3], v[3];
    corner_uvs(uv, tri, t, u, v);
    const Shifts s = wrap_shifts(u, v, t);
    for (int64_t i = 0; i < s.nv; ++i)
      for (int64_t j = 0; j < s.nu; ++j) {
        int64_t x[3], y[3];
        for (int k = 0; k < 3; ++k) {
          x[k] = std::llround((u[k] + static_cast<double>(s.u0 - j)) * scale);
          y[k] = std::llround((v[k] + static_cast<double>(s.v0 - i)) * scale);
        }
        claim_triangle(static_cast<int32_t>(t), x, y, size, claims);
      }
  }
  return claims;
}

void normalise3(double* v) {
  const double n = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  for (int d = 0; d < 3; ++d) v[d] /= n;
}

bool usable(const double* v) {
  const double n2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
  return n2 > 1e-30 && std::isfinite(n2);
}

// The mesh's arrays, checked and contiguous (float32 positions, normals, uvs; int64 triangles).
struct MeshArrays {
  torch::Tensor pos, nrm, uv, tri;
};

MeshArrays mesh_arrays(const TriangleMesh& mesh) {
  auto check2 = [](const torch::Tensor& t, const char* name, int64_t cols, int64_t rows) {
    TORCH_CHECK(t.defined() && t.dim() == 2 && t.size(1) == cols && (rows < 0 || t.size(0) == rows),
                "rasterise_atlas: mesh.", name, " must be [", rows < 0 ? std::string("n") : std::to_string(rows),
                ", ", cols, "], got ", t.defined() ? shape_string(t) : std::string("undefined"));
  };
  check2(mesh.positions, "positions", 3, -1);
  const int64_t n_v = mesh.positions.size(0);
  check2(mesh.normals, "normals", 3, n_v);
  check2(mesh.uvs, "uvs", 2, n_v);
  check2(mesh.triangles, "triangles", 3, -1);
  MeshArrays a{mesh.positions.to(torch::kFloat32).contiguous(), mesh.normals.to(torch::kFloat32).contiguous(),
               mesh.uvs.to(torch::kFloat32).contiguous(), mesh.triangles.to(torch::kInt64).contiguous()};
  TORCH_CHECK(torch::isfinite(a.uv).all().item<bool>(), "rasterise_atlas: mesh.uvs has NaN or Inf values");
  if (a.tri.numel())
    TORCH_CHECK(a.tri.min().item<int64_t>() >= 0 && a.tri.max().item<int64_t>() < n_v,
                "rasterise_atlas: mesh.triangles has vertex indices outside [0, ", n_v, ")");
  return a;
}

// Barycentrics b of texel's centre in triangle t, at the wrapping shift that puts it most inside, clamped to the
// triangle (snapping may put a covered centre a hair outside).
void texel_barycentrics(const float* uv, const int64_t* tri, int64_t t, int64_t size, int64_t texel, double b[3]) {
  double u[3], v[3];
  corner_uvs(uv, tri, t, u, v);
  const Shifts s = wrap_shifts(u, v, t);
  double x[3], y[3];
  for (int k = 0; k < 3; ++k) x[k] = u[k] * size, y[k] = v[k] * size;
  double best = -std::numeric_limits<double>::infinity();
  b[0] = b[1] = b[2] = 1.0 / 3;
  for (int64_t i = 0; i < s.nv; ++i)
    for (int64_t j = 0; j < s.nu; ++j) {
      const double px = texel % size + 0.5 - static_cast<double>((s.u0 - j) * size);
      const double py = static_cast<double>(texel / size) + 0.5 - static_cast<double>((s.v0 - i) * size);
      double w[3] = {edge(x[1], y[1], x[2], y[2], px, py), edge(x[2], y[2], x[0], y[0], px, py),
                     edge(x[0], y[0], x[1], y[1], px, py)};
      const double area = w[0] + w[1] + w[2];
      if (area == 0) continue;  // collinear UVs that snapping made a sliver
      for (double& e : w) e /= area;
      const double worst = std::min({w[0], w[1], w[2]});
      if (worst > best) best = worst, std::copy(w, w + 3, b);
    }
  double sum = 0;
  for (int k = 0; k < 3; ++k) sum += (b[k] = std::max(0.0, b[k]));
  for (int k = 0; k < 3; ++k) b[k] = sum > 0 ? b[k] / sum : 1.0 / 3;
}

// Fill texel i of the atlas from triangle t: barycentrics of the texel centre from the unsnapped UVs (clamped to
// the triangle), interpolated position and normal, face normal.
void interpolate_texel(const MeshArrays& m, int64_t size, int64_t texel, int64_t t, int64_t i, TextureAtlas& out) {
  const float* uv = m.uv.data_ptr<float>();
  const float* pos = m.pos.data_ptr<float>();
  const float* nrm = m.nrm.data_ptr<float>();
  const int64_t* v = m.tri.data_ptr<int64_t>() + 3 * t;
  double b[3];
  texel_barycentrics(uv, m.tri.data_ptr<int64_t>(), t, size, texel, b);
  double p[3] = {0, 0, 0}, n[3] = {0, 0, 0}, e1[3], e2[3];
  for (int d = 0; d < 3; ++d) {
    for (int k = 0; k < 3; ++k) p[d] += b[k] * pos[3 * v[k] + d], n[d] += b[k] * nrm[3 * v[k] + d];
    e1[d] = pos[3 * v[1] + d] - pos[3 * v[0] + d], e2[d] = pos[3 * v[2] + d] - pos[3 * v[0] + d];
  }
  double g[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
  if (!usable(n)) std::copy(g, g + 3, n);  // opposing vertex normals: fall back to the face
  if (!usable(g)) std::copy(n, n + 3, g);  // a degenerate face: fall back to the shading normal
  if (!usable(n)) n[0] = n[1] = 0, n[2] = 1, std::copy(n, n + 3, g);
  normalise3(n);
  normalise3(g);
  float* P = out.position.data_ptr<float>() + 3 * i;
  float* N = out.normal.data_ptr<float>() + 3 * i;
  float* G = out.geometric_normal.data_ptr<float>() + 3 * i;
  float* B = out.barycentric.data_ptr<float>() + 3 * i;
  for (int d = 0; d < 3; ++d)
    P[d] = static_cast<float>(p[d]), N[d] = static_cast<float>(n[d]), G[d] = static_cast<float>(g[d]),
    B[d] = static_cast<float>(b[d]);
}

}  // namespace

TextureAtlas rasterise_atlas(const TriangleMesh& mesh, int64_t size) {
  TORCH_CHECK(size >= 1 && size <= kMaxSize, "rasterise_atlas: size must be in [1, ", kMaxSize, "], got ", size);
  const MeshArrays m = mesh_arrays(mesh);
  const Claims claims = claim_texels(m.uv.data_ptr<float>(), m.tri.data_ptr<int64_t>(), m.tri.size(0), size);
  std::vector<int64_t> texels;
  for (int64_t i = 0; i < size * size; ++i)
    if (claims.owner[i] >= 0) texels.push_back(i);
  const int64_t n_p = static_cast<int64_t>(texels.size());
  TORCH_CHECK(n_p > 0, "rasterise_atlas: no texel of the ", size, " x ", size, " atlas is covered by the UVs of ",
              mesh.source.empty() ? std::string("the mesh") : mesh.source, " (", m.tri.size(0), " triangles)");
  TextureAtlas out;
  out.size = size;
  out.overlapping = claims.overlapping;
  out.texel = torch::from_blob(texels.data(), {n_p}, torch::kInt64).clone();
  out.triangle = torch::empty({n_p}, torch::kInt64);
  out.position = torch::empty({n_p, 3}, torch::kFloat32);
  out.normal = torch::empty({n_p, 3}, torch::kFloat32);
  out.geometric_normal = torch::empty({n_p, 3}, torch::kFloat32);
  out.barycentric = torch::empty({n_p, 3}, torch::kFloat32);
  int64_t* triangle = out.triangle.data_ptr<int64_t>();
  at::parallel_for(0, n_p, 4096, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      triangle[i] = claims.owner[texels[i]];
      interpolate_texel(m, size, texels[i], triangle[i], i, out);
    }
  });
  return out;
}

}  // namespace den
