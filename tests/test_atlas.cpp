// rasterise_atlas: exact coverage of texel centres (each once, no gaps along shared edges or around shared
// vertices, whatever the winding), linear interpolation, first triangle wins on overlap, errors; and the texel
// count of a real model against its UV area.
#include "test_support.h"

#include <den/scene/atlas.h>

#include <cmath>
#include <random>
#include <vector>

namespace {

const std::string kAtlasModels = std::string(DEN_SHARED_DIR) + "/data/gltf/";

// A mesh from flat lists: uvs (2 per vertex), triangles (3 per triangle); positions an affine map of the uvs
// (P = (2u + 1, -3v, 0.5u + v)) and normals +z unless given.
den::TriangleMesh uv_mesh(const std::vector<float>& uvs, const std::vector<int>& triangles,
                          std::vector<float> normals = {}) {
  den::TriangleMesh m;
  m.uvs = torch::tensor(uvs).reshape({-1, 2});
  const auto u = m.uvs.select(1, 0), v = m.uvs.select(1, 1);
  m.positions = torch::stack({2 * u + 1, -3 * v, 0.5 * u + v}, 1);
  m.normals = normals.empty() ? torch::tensor({0.0f, 0.0f, 1.0f}).expand({m.uvs.size(0), 3}).contiguous()
                              : torch::tensor(normals).reshape({-1, 3});
  m.triangles = torch::tensor(triangles, torch::kInt).reshape({-1, 3});
  return m;
}

// The uv of each atlas texel's centre, [n_p, 2].
torch::Tensor texel_uv(const den::TextureAtlas& a) {
  const auto row = torch::div(a.texel, a.size, "floor"), col = a.texel.remainder(a.size);
  return (torch::stack({col, row}, 1).to(torch::kFloat) + 0.5) / a.size;
}

void expect_each_texel_once(const den::TextureAtlas& a) {
  EXPECT_EQ(a.n_p(), a.size * a.size);
  EXPECT_TRUE(torch::equal(a.texel, torch::arange(a.size * a.size)));
  EXPECT_EQ(a.overlapping, 0);
}

TEST(AtlasQuad, CoversEveryTexelOnceAndInterpolatesLinearly) {
  const std::vector<float> normals{0, 0, 1, 1, 0, 0, 0, 1, 0, 0, 0, 1};
  const auto mesh = uv_mesh({0, 0, 1, 0, 1, 1, 0, 1}, {0, 1, 2, 0, 2, 3}, normals);
  for (int64_t size : {1, 7, 16}) {
    SCOPED_TRACE("size " + std::to_string(size));
    const auto a = den::rasterise_atlas(mesh, size);
    expect_each_texel_once(a);
    const auto uv = texel_uv(a);
    const auto u = uv.select(1, 0), v = uv.select(1, 1);
    EXPECT_TRUE(torch::allclose(a.position, torch::stack({2 * u + 1, -3 * v, 0.5 * u + v}, 1), 0, 1e-5));
    // The barycentrics reproduce the texel's uv, and the shading normal is their renormalised blend.
    const auto corners = mesh.triangles.to(torch::kLong).index({a.triangle});  // [n_p, 3]
    const auto w = a.barycentric.unsqueeze(2);
    EXPECT_TRUE(torch::allclose((mesh.uvs.index({corners}) * w).sum(1), uv, 0, 1e-6));
    EXPECT_TRUE(torch::allclose(a.barycentric.sum(1), torch::ones({a.n_p()}), 0, 1e-6));
    EXPECT_GE(a.barycentric.min().item<float>(), 0.0f);
    const auto n = (mesh.normals.index({corners}) * w).sum(1);
    EXPECT_TRUE(torch::allclose(a.normal, n / n.norm(2, 1, true), 0, 1e-5));
    // Face normal of the plane P(u, v): dP/du x dP/dv = (2, 0, 0.5) x (0, -3, 1) = (1.5, -2, -6).
    const auto g = torch::tensor({1.5f, -2.0f, -6.0f});
    EXPECT_TRUE(torch::allclose(a.geometric_normal, (g / g.norm()).expand({a.n_p(), 3}), 0, 1e-5));
  }
}

TEST(AtlasTies, HalfOpenRectangleOnTexelCentres) {
  // Corners on the centres of texels 1 and 6 of 8: the centres on its boundary go to one side only.
  const float lo = 1.5f / 8, hi = 6.5f / 8;
  const auto a = den::rasterise_atlas(uv_mesh({lo, lo, hi, lo, hi, hi, lo, hi}, {0, 1, 2, 0, 2, 3}), 8);
  EXPECT_EQ(a.n_p(), 25);
  EXPECT_EQ(a.overlapping, 0);
}

TEST(AtlasTies, FanAroundATexelCentre) {
  // Eight triangles around the centre of texel (4, 4) out to the square's corners and edge midpoints.
  const float c = 4.5f / 8;
  const std::vector<float> uvs{c, c, 0, 0, c, 0, 1, 0, 1, c, 1, 1, c, 1, 0, 1, 0, c};
  std::vector<int> tri;
  for (int k = 0; k < 8; ++k) tri.insert(tri.end(), {0, 1 + k, 1 + (k + 1) % 8});
  const auto a = den::rasterise_atlas(uv_mesh(uvs, tri), 8);
  expect_each_texel_once(a);
}

TEST(AtlasTies, JitteredGridWithMixedWindingHasNoGapsOrDoubleCounts) {
  // A grid of 4 x 4-texel cells over [0, 1]^2, interior points moved by half-texel steps (so edges and vertices
  // fall on texel centres), cut along random diagonals, half of the triangles wound clockwise.
  const int64_t size = 32, cells = 8;
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> jitter(-1, 1), coin(0, 1);
  std::vector<float> uvs;
  for (int r = 0; r <= cells; ++r)
    for (int c = 0; c <= cells; ++c) {
      const bool interior = r > 0 && r < cells && c > 0 && c < cells;
      const int dx = interior ? jitter(rng) : 0, dy = interior ? jitter(rng) : 0;
      uvs.push_back((c * 8.0f + dx) / (2 * size)), uvs.push_back((r * 8.0f + dy) / (2 * size));
    }
  std::vector<int> tri;
  auto add = [&](int a, int b, int c) {
    if (coin(rng)) std::swap(b, c);
    tri.insert(tri.end(), {a, b, c});
  };
  for (int r = 0; r < cells; ++r)
    for (int c = 0; c < cells; ++c) {
      const int p00 = r * (cells + 1) + c, p01 = p00 + 1, p10 = p00 + cells + 1, p11 = p10 + 1;
      if (coin(rng))
        add(p00, p01, p11), add(p00, p11, p10);
      else
        add(p00, p01, p10), add(p01, p11, p10);
    }
  expect_each_texel_once(den::rasterise_atlas(uv_mesh(uvs, tri), size));
}

TEST(AtlasWrap, UvsRepeatLikeGltfsDefaultSampler) {
  // The unit quad moved up by one in v lands on the same texels with the same positions relative to its UVs;
  // one straddling u = 1 wraps round to u = 0 and still covers every texel once.
  const auto shifted = den::rasterise_atlas(uv_mesh({0, 1, 1, 1, 1, 2, 0, 2}, {0, 1, 2, 0, 2, 3}), 8);
  expect_each_texel_once(shifted);
  const auto uv = texel_uv(shifted);
  const auto u = uv.select(1, 0), v = uv.select(1, 1) + 1;
  EXPECT_TRUE(torch::allclose(shifted.position, torch::stack({2 * u + 1, -3 * v, 0.5 * u + v}, 1), 0, 1e-5));
  const auto straddling = den::rasterise_atlas(uv_mesh({0.5, 0, 1.5, 0, 1.5, 1, 0.5, 1}, {0, 1, 2, 0, 2, 3}), 8);
  expect_each_texel_once(straddling);
  const auto wrapped_u = texel_uv(straddling).select(1, 0);
  const auto expected_u = torch::where(wrapped_u < 0.5, wrapped_u + 1, wrapped_u);
  EXPECT_TRUE(torch::allclose(straddling.position.select(1, 0), 2 * expected_u + 1, 0, 1e-5));
}

TEST(AtlasOverlap, FirstTriangleWinsAndOverlapIsCounted) {
  // The same UV triangle twice (the second wound the other way), then a third triangle elsewhere.
  const std::vector<float> uvs{0, 0, 1, 0, 0, 1, 1, 1};
  const auto a = den::rasterise_atlas(uv_mesh(uvs, {0, 1, 2, 0, 2, 1, 1, 3, 2}), 16);
  EXPECT_EQ(a.n_p(), 256);
  const auto first = a.triangle == 0;
  EXPECT_EQ(a.overlapping, first.sum().item<int64_t>());
  EXPECT_EQ((a.triangle == 1).sum().item<int64_t>(), 0);
  EXPECT_EQ(a.overlapping + (a.triangle == 2).sum().item<int64_t>(), 256);
}

TEST(AtlasErrors, BadSizeNoCoverageAndFarUvs) {
  const auto quad = uv_mesh({0, 0, 1, 0, 1, 1, 0, 1}, {0, 1, 2, 0, 2, 3});
  EXPECT_THROW(den::rasterise_atlas(quad, 0), c10::Error);
  EXPECT_THROW(den::rasterise_atlas(quad, 1 << 16), c10::Error);
  const auto flat = uv_mesh({0, 0, 1, 1, 0.5, 0.5}, {0, 1, 2});  // zero UV area: skipped, so nothing is covered
  try {
    den::rasterise_atlas(flat, 8);
    ADD_FAILURE() << "expected a c10::Error";
  } catch (const c10::Error& e) {
    EXPECT_NE(std::string(e.what_without_backtrace()).find("no texel"), std::string::npos);
  }
  EXPECT_THROW(den::rasterise_atlas(uv_mesh({0, 0, 40, 0, 0, 1}, {0, 1, 2}), 8), c10::Error);
  auto bad = quad;
  bad.triangles[1][2] = 9;
  EXPECT_THROW(den::rasterise_atlas(bad, 8), c10::Error);
}

TEST(AtlasModels, SuzanneCoverageMatchesUvArea) {
  const std::string path = kAtlasModels + "Suzanne/Suzanne.gltf";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "glTF model not found at " << path << ": skipping";
  const auto mesh = den::load_gltf(path);
  const int64_t size = 512;
  const auto a = den::rasterise_atlas(mesh, size);
  // Sum of the triangles' UV areas, in texels: the covered texels plus those claimed twice.
  const auto t = mesh.triangles.to(torch::kLong);
  const auto uv0 = mesh.uvs.index({t.select(1, 0)}), e1 = mesh.uvs.index({t.select(1, 1)}) - uv0,
             e2 = mesh.uvs.index({t.select(1, 2)}) - uv0;
  const double area = 0.5 * (e1.select(1, 0) * e2.select(1, 1) - e1.select(1, 1) * e2.select(1, 0))
                                 .abs()
                                 .sum()
                                 .item<double>() *
                      size * size;
  EXPECT_NEAR(static_cast<double>(a.n_p() + a.overlapping), area, 0.01 * area);
  // Every texel lies on its triangle and inside the mesh's bounds.
  const auto corners = mesh.positions.index({t.index({a.triangle})});  // [n_p, 3, 3]
  EXPECT_TRUE(torch::allclose((corners * a.barycentric.unsqueeze(2)).sum(1), a.position, 0, 1e-5));
  const auto bounds = den::mesh_bounds(mesh);
  EXPECT_TRUE((a.position >= bounds[0] - 1e-6).all().item<bool>());
  EXPECT_TRUE((a.position <= bounds[1] + 1e-6).all().item<bool>());
  EXPECT_TRUE(torch::allclose(a.normal.norm(2, 1), torch::ones({a.n_p()}), 0, 1e-5));
  EXPECT_GT((a.normal * a.geometric_normal).sum(1).gt(0).to(torch::kFloat).mean().item<float>(), 0.99f);
}

}  // namespace
