// den synth: the material layout, the analytic and measured materials, the rig, the renderer against closed-form
// pixels and a shadow, and a whole small capture written and read back (../shared's Suzanne; skipped without it).
#include "gltf_test_support.h"
#include "test_support.h"

#include <den/io/exr.h>
#include <den/io/png.h>
#include <den/scene/atlas.h>
#include <den/scene/scene_description.h>
#include <den/synth/ground_truth.h>
#include <den/synth/layout.h>
#include <den/synth/material_texture.h>
#include <den/synth/materials.h>
#include <den/synth/render.h>
#include <den/synth/rig.h>
#include <den/synth/synth.h>
#include <den/util/tensor_options.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstring>
#include <fstream>

namespace {

namespace fs = std::filesystem;
using den::test::TempDir;
using nlohmann::json;

using den::kF64;
const std::string kSharedData = DEN_SHARED_DIR;
const std::string kSuzanne = kSharedData + "/data/gltf/Suzanne/Suzanne.gltf";
const std::string kPaperWhite = kSharedData + "/data/rgl/paper_white_rgb.bsdf";

#define REQUIRE_SHARED_FILE(path) \
  if (!fs::exists(path)) GTEST_SKIP() << "shared data not found at " << (path) << " (../shared is absent): skipping"

// ---------------------------------------------------------------------------------------------------------
// A glTF of axis-aligned quads in planes z = const, written with a base64 data-URI buffer.

struct Quad {
  double x0, x1, y0, y1, z;
  bool up = true;  // front face (counter-clockwise) towards +z, else towards -z
  double du = 0;   // added to u: a quad placed elsewhere in the texture (a UV seam at a shared edge)
};

std::string write_quads(const TempDir& dir, const std::vector<Quad>& quads) {
  std::vector<float> pos, nrm, uv;
  std::vector<uint32_t> idx;
  for (const auto& q : quads) {
    const uint32_t base = static_cast<uint32_t>(pos.size() / 3);
    const double xs[4] = {q.x0, q.x1, q.x1, q.x0}, ys[4] = {q.y0, q.y0, q.y1, q.y1};
    for (int c = 0; c < 4; ++c) {
      pos.insert(pos.end(), {float(xs[c]), float(ys[c]), float(q.z)});
      nrm.insert(nrm.end(), {0.f, 0.f, q.up ? 1.f : -1.f});
      uv.insert(uv.end(), {float((xs[c] + 2) / 4 + q.du), float((2 - ys[c]) / 4)});
    }
    if (q.up)
      idx.insert(idx.end(), {base, base + 1, base + 2, base, base + 2, base + 3});
    else
      idx.insert(idx.end(), {base, base + 2, base + 1, base, base + 3, base + 2});
  }
  std::vector<uint8_t> bytes;
  json views = json::array(), accessors = json::array();
  auto add = [&](const void* data, size_t size, int component, size_t count, const char* type) {
    views.push_back({{"buffer", 0}, {"byteOffset", bytes.size()}, {"byteLength", size}});
    const auto* p = static_cast<const uint8_t*>(data);
    bytes.insert(bytes.end(), p, p + size);
    accessors.push_back({{"bufferView", views.size() - 1}, {"componentType", component}, {"count", count},
                         {"type", type}});
  };
  const size_t nv = pos.size() / 3;
  add(pos.data(), pos.size() * 4, 5126, nv, "VEC3");
  add(nrm.data(), nrm.size() * 4, 5126, nv, "VEC3");
  add(uv.data(), uv.size() * 4, 5126, nv, "VEC2");
  add(idx.data(), idx.size() * 4, 5125, idx.size(), "SCALAR");
  float lo[3] = {1e9f, 1e9f, 1e9f}, hi[3] = {-1e9f, -1e9f, -1e9f};
  for (size_t i = 0; i < pos.size(); ++i) {
    lo[i % 3] = std::min(lo[i % 3], pos[i]);
    hi[i % 3] = std::max(hi[i % 3], pos[i]);
  }
  accessors[0]["min"] = {lo[0], lo[1], lo[2]};
  accessors[0]["max"] = {hi[0], hi[1], hi[2]};
  json doc = {{"asset", {{"version", "2.0"}}},
              {"scene", 0},
              {"scenes", {{{"nodes", {0}}}}},
              {"nodes", {{{"mesh", 0}}}},
              {"meshes", {{{"primitives", {{{"attributes", {{"POSITION", 0}, {"NORMAL", 1}, {"TEXCOORD_0", 2}}},
                                            {"indices", 3}}}}}}},
              {"accessors", accessors},
              {"bufferViews", views},
              {"buffers", {{{"byteLength", bytes.size()},
                            {"uri", "data:application/octet-stream;base64," + den::test::base64_encode(bytes)}}}}};
  const std::string path = dir.file("quads.gltf");
  den::test::write_text(path, doc.dump());
  return path;
}

// One material over everything.
den::SynthScene single_material_scene(const std::string& mesh, const den::SynthMaterial& material) {
  den::MaterialLayout layout(torch::zeros({1, 3}, kF64), torch::zeros({1}, torch::kInt64), 1, 0.05);
  auto m = den::load_gltf(mesh);
  den::MaterialTexture texture(layout, den::rasterise_atlas(m, 32));
  return den::SynthScene(std::move(m), {material}, texture);
}

den::RigView top_view(double height, int64_t size, double focal, den::LightType type,
                      std::array<double, 3> light_position = {0, 0, 0}) {
  den::RigView view;
  view.camera = den::look_at_camera({0, 0, height}, {0, 0, 0}, size, size, focal);
  view.light.type = type;
  view.light.position = type == den::LightType::Colocated ? view.camera.centre() : light_position;
  view.light.intensity = {1, 1, 1};
  return view;
}

// The uv of each covered texel's centre: [n_p, 2] float64, ((col + 0.5) / S, (row + 0.5) / S).
torch::Tensor texel_centre_uv(const den::TextureAtlas& atlas) {
  const int64_t s = atlas.size;
  auto texel = atlas.texel.to(torch::kInt64);
  auto col = torch::remainder(texel, s).to(torch::kFloat64), row = torch::div(texel, s, "floor").to(torch::kFloat64);
  return torch::stack({(col + 0.5) / static_cast<double>(s), (row + 0.5) / static_cast<double>(s)}, 1);
}

// The world direction through pixel (row, col)'s centre.
std::array<double, 3> pixel_ray(const den::PinholeCamera& cam, int64_t row, int64_t col) {
  const double d[3] = {(col + 0.5 - cam.cx) / cam.fx, (row + 0.5 - cam.cy) / cam.fy, 1.0};
  std::array<double, 3> w{};
  for (int r = 0; r < 3; ++r)
    w[r] = cam.camera_to_world[4 * r] * d[0] + cam.camera_to_world[4 * r + 1] * d[1] +
           cam.camera_to_world[4 * r + 2] * d[2];
  const double n = std::sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
  return {w[0] / n, w[1] / n, w[2] / n};
}

// ---------------------------------------------------------------------------------------------------------
// Layout

TEST(SynthLayout, WeightsAreNonNegativeSumToOneAndEveryMaterialHasArea) {
  for (int64_t k : {1, 2, 5}) {
    // The "surface": a ring in space, so that seeds must come from it for every material to land on it.
    auto t = torch::rand({4000}, kF64) * 2 * M_PI;
    auto surface = torch::stack({0.5 + 0.3 * torch::cos(t), 0.5 + 0.3 * torch::sin(t), torch::zeros_like(t)}, 1);
    den::MaterialLayout layout(den::LayoutOptions().n_materials(k).seed(7), surface);
    ASSERT_EQ(layout.seeds().size(0), 3 * k);
    auto w = layout.weights(torch::rand({20000, 3}, kF64));
    EXPECT_GE(w.min().item<double>(), 0.0);
    EXPECT_LT((w.sum(1) - 1).abs().max().item<double>(), 1e-12);
    auto area = layout.area_fractions(surface);
    EXPECT_GT(area.min().item<double>(), 0.5 / static_cast<double>(3 * k)) << area;
  }
}

TEST(SynthLayout, BorderBlendFollowsTheDocumentedWidth) {
  // Two cells at x = 0.25 and 0.75: the border is the plane x = 0.5; at border_width / 2 from it the weights are
  // logistic(2) = 0.881 / 0.119, on it 0.5 / 0.5, at a cell's seed essentially 1.
  const double width = 0.02;
  den::MaterialLayout layout(torch::tensor({{0.25, 0.5, 0.0}, {0.75, 0.5, 0.0}}, kF64), torch::tensor({0, 1}), 2,
                             width);
  auto w = layout.weights(torch::tensor({{0.5, 0.5, 0.3}, {0.5 - width / 2, 0.3, -0.2}, {0.25, 0.5, 0.0}}, kF64));
  EXPECT_NEAR(w[0][0].item<double>(), 0.5, 1e-12);
  EXPECT_NEAR(w[1][0].item<double>(), 1.0 / (1.0 + std::exp(-2.0)), 1e-9);
  EXPECT_GT(w[2][0].item<double>(), 1.0 - 1e-12);
}

TEST(SynthLayout, UvsOutsideTheUnitSquareWrap) {
  // A mesh whose UVs sit in [0, 1] x [1, 2] (as DamagedHelmet's do) covers the texels, with the same surface
  // points, that it covers shifted into the unit tile; the texture reads the same weights at uv and uv + (-2, 1).
  TempDir dir;
  auto mesh = den::load_gltf(write_quads(dir, {{-2, 2, -4, -3, 0}}));  // v = (2 - y) / 4 in [1.25, 1.5]
  ASSERT_GE(mesh.uvs.select(1, 1).min().item<float>(), 1.0f);
  auto unit_tile = mesh;
  unit_tile.uvs = mesh.uvs - torch::tensor({{0.0f, 1.0f}});
  const auto a = den::rasterise_atlas(mesh, 32), b = den::rasterise_atlas(unit_tile, 32);
  ASSERT_GT(a.n_p(), 0);
  EXPECT_TRUE(torch::equal(a.texel, b.texel));
  EXPECT_TRUE(torch::allclose(a.position, b.position, 1e-5, 1e-6));
  den::MaterialLayout layout(den::LayoutOptions().n_materials(2).cells_per_material(2).border_width(0.5).seed(1),
                             a.position);
  den::MaterialTexture texture(layout, a);
  auto uv = torch::rand({1000, 2}, kF64), x = torch::zeros({1000, 3}, kF64);
  auto w = texture.weights(uv, x), w_shifted = texture.weights(uv + torch::tensor({{-2.0, 1.0}}, kF64), x);
  EXPECT_TRUE(torch::allclose(w, w_shifted, 0, 1e-9));
  EXPECT_LT((w.sum(1) - 1).abs().max().item<double>(), 1e-12);
}

TEST(SynthTexture, TexelCentresReadTheLayoutAtTheirSurfacePoints) {
  // The ground-truth map holds the layout at each texel's own surface point, and a lookup at a texel centre
  // returns exactly that texel (bilinear weights 1, 0, 0, 0).
  TempDir dir;
  auto mesh = den::load_gltf(write_quads(dir, {{-1, 1, -1, 1, 0}}));
  const auto atlas = den::rasterise_atlas(mesh, 32);
  den::MaterialLayout layout(den::LayoutOptions().n_materials(3).border_width(0.3).seed(4), atlas.position);
  den::MaterialTexture texture(layout, atlas);
  auto expected = layout.weights(atlas.position);
  auto map = texture.texel_weights().view({-1, 3}).index_select(0, atlas.texel).to(torch::kFloat64);
  EXPECT_LT((map - expected).abs().max().item<double>(), 1e-6);
  auto centres = texel_centre_uv(atlas);
  auto read = texture.weights(centres, torch::zeros({centres.size(0), 3}, kF64));
  EXPECT_LT((read - expected).abs().max().item<double>(), 1e-12);
  // Uncovered texels stay 0 in the map.
  EXPECT_EQ(texture.texel_weights().sum().item<double>(), static_cast<double>(atlas.n_p()));
}

TEST(SynthTexture, MaterialsAreContinuousAcrossAUvSeam) {
  // Two quads side by side in space (x in [-1, 0] and [0, 1], sharing the edge x = 0) but far apart in the
  // texture: a layout in UV would jump at the shared edge; the baked spatial layout reads the same weights on
  // both sides of it (to the texture's resolution).
  TempDir dir;
  auto mesh = den::load_gltf(write_quads(dir, {{-1, 0, -1, 1, 0}, {0, 1, -1, 1, 0, true, 0.25}}));
  const auto atlas = den::rasterise_atlas(mesh, 128);
  den::MaterialLayout layout(torch::tensor({{-0.5, 0.0, 0.0}, {0.5, 0.0, 0.0}}, kF64), torch::tensor({0, 1}), 2,
                             0.5);
  den::MaterialTexture texture(layout, atlas);
  // Hits just either side of the shared edge: find their uv through the mesh's triangles' own UVs.
  const float y = 0.3f;
  auto shade_uv = [&](float x) {
    // The renderer's uv at (x, y, 0): barycentric interpolation on the quad that holds x.
    auto tri = mesh.triangles.to(torch::kInt64);
    for (int64_t t = 0; t < tri.size(0); ++t) {
      auto p = mesh.positions.index_select(0, tri[t]).to(torch::kFloat64);
      auto uv = mesh.uvs.index_select(0, tri[t]).to(torch::kFloat64);
      auto e1 = p[1] - p[0], e2 = p[2] - p[0], q = torch::tensor({x, y, 0.0f}, kF64) - p[0];
      const double d = (e1[0] * e2[1] - e1[1] * e2[0]).item<double>();
      const double b1 = (q[0] * e2[1] - q[1] * e2[0]).item<double>() / d;
      const double b2 = (e1[0] * q[1] - e1[1] * q[0]).item<double>() / d;
      if (b1 >= 0 && b2 >= 0 && b1 + b2 <= 1) return (uv[0] + b1 * (uv[1] - uv[0]) + b2 * (uv[2] - uv[0])).unsqueeze(0);
    }
    ADD_FAILURE() << "no triangle holds x = " << x;
    return torch::zeros({1, 2}, kF64);
  };
  auto left = shade_uv(-0.01f), right = shade_uv(0.01f);
  ASSERT_GT((left - right).abs().max().item<double>(), 0.1) << "the quads should sit apart in the texture";
  auto at = [&](const torch::Tensor& uv, float x) {
    return texture.weights(uv, torch::tensor({{x, y, 0.0f}}, kF64));
  };
  auto wl = at(left, -0.01f), wr = at(right, 0.01f);
  // The layout's own weights at x = -0.01 and 0.01 differ by about 0.04 in this blend (width 0.5).
  EXPECT_LT((wl - wr).abs().max().item<double>(), 0.1) << wl << wr;
  EXPECT_NEAR(wl[0][0].item<double>(), 0.5, 0.1);
}

// ---------------------------------------------------------------------------------------------------------
// Materials

TEST(SynthMaterials, GgxNdfIntegratesToOne) {
  for (double alpha : {0.05, 0.25, 0.8}) {
    auto m = den::SynthMaterial::parse("ggx:alpha=" + std::to_string(alpha));
    EXPECT_NEAR(den::ndf_hemisphere_integral(m), 1.0, 1e-5) << alpha;
    // An independent quadrature, in theta (trapezoid on 200001 points).
    auto theta = torch::linspace(0, M_PI / 2, 200001, kF64);
    auto f = m.ndf(theta) * torch::cos(theta) * torch::sin(theta) * 2 * M_PI;
    EXPECT_NEAR(torch::trapezoid(f, theta).item<double>(), 1.0, 1e-4) << alpha;
  }
}

TEST(SynthMaterials, AnalyticBrdfIsReciprocalAndZeroBelowTheHorizon) {
  auto upper = [](int64_t n) {
    auto v = torch::randn({n, 3}, kF64);
    v.select(1, 2).abs_();
    return v / v.norm(2, 1, true);
  };
  for (const auto& name : den::synth_preset_names()) {
    auto m = den::SynthMaterial::parse(name);
    auto wi = upper(500), wo = upper(500);
    auto a = m.eval(wi, wo), b = m.eval(wo, wi);
    EXPECT_TRUE(torch::allclose(a, b, 1e-12, 1e-14)) << name;
    EXPECT_GT(a.min().item<double>(), 0.0) << name;
    auto below = wi.clone();
    below.select(1, 2).neg_();
    EXPECT_EQ(m.eval(below, wo).abs().max().item<double>(), 0.0) << name;
  }
}

TEST(SynthMaterials, SpecsParseAndBadSpecsNameWhatWasExpected) {
  auto m = den::SynthMaterial::parse("ggx:kd=0.6/0.1/0.1:alpha=0.3:ks=2:f0=0.05");
  EXPECT_EQ(m.kind(), den::SynthMaterial::Kind::Analytic);
  EXPECT_DOUBLE_EQ(m.lobe().alpha, 0.3);
  EXPECT_DOUBLE_EQ(m.lobe().k_d[1], 0.1);
  EXPECT_DOUBLE_EQ(m.lobe().k_s[2], 2.0);
  EXPECT_DOUBLE_EQ(m.lobe().f0, 0.05);
  auto expect_error = [](const std::string& spec, const std::string& needle) {
    try {
      den::SynthMaterial::parse(spec);
      ADD_FAILURE() << spec << " parsed";
    } catch (const c10::Error& e) {
      const std::string what = e.what_without_backtrace();
      EXPECT_NE(what.find(spec), std::string::npos) << what;
      EXPECT_NE(what.find(needle), std::string::npos) << what;
    }
  };
  expect_error("purple-velvet", "red-plastic");
  expect_error("ggx:alpha=abc", "finite number");
  expect_error("ggx:alpha=2", "[0.01, 1]");
  expect_error("ggx:kd=0.1/0.2", "R/G/B");
  expect_error("ggx:shine=3", "unknown key");
  expect_error("/nonexistent/thing.bsdf", ".bsdf");
}

TEST(SynthMaterials, MeasuredMaterialEvaluatesAndNormalises) {
  REQUIRE_SHARED_FILE(kPaperWhite);
  auto m = den::SynthMaterial::parse(kPaperWhite);
  EXPECT_EQ(m.kind(), den::SynthMaterial::Kind::Rgl);
  EXPECT_EQ(m.name(), "paper_white_rgb");
  auto w = torch::tensor({{0.3, 0.1, 0.9}}, kF64);
  w = w / w.norm(2, 1, true);
  EXPECT_GT(m.eval(w, w).min().item<double>(), 0.0);
  EXPECT_NEAR(den::ndf_hemisphere_integral(m), 1.0, 0.05);
  // f_r (i.n) is the stored measurement, bounded, even at grazing views (the camera is the conditioning
  // direction: materials.h). The measured peak of paper_white is below 3 / sr; 10 leaves room.
  auto dir = [](const torch::Tensor& t, const torch::Tensor& p) {
    return torch::stack({torch::sin(t) * torch::cos(p), torch::sin(t) * torch::sin(p), torch::cos(t)}, 1);
  };
  const int64_t n = 200000;
  auto wi = dir(torch::rand({n}, kF64) * (M_PI / 2), torch::rand({n}, kF64) * 2 * M_PI);
  auto wo = dir(torch::rand({n}, kF64) * (M_PI / 2), torch::rand({n}, kF64) * 2 * M_PI);
  EXPECT_LT((m.eval(wi, wo) * wi.select(1, 2).unsqueeze(1)).max().item<double>(), 10.0);
  auto j = den::material_ground_truth(m);
  EXPECT_EQ(j["kind"], "rgl");
  EXPECT_EQ(j["ndf"]["D"].size(), 90u);
}

// ---------------------------------------------------------------------------------------------------------
// Rig

TEST(SynthRig, CamerasLookAtTheCentreAndTheSphereFits) {
  for (auto layout : {den::RigLayout::Sphere, den::RigLayout::Turntable}) {
    for (auto lights : {den::RigLights::Colocated, den::RigLights::Point}) {
      const auto opts = den::RigOptions().layout(layout).lights(lights).views(13).image_size(100).seed(3);
      const std::array<double, 3> c{1, 2, 3};
      const double r = 0.5;
      auto views = den::make_rig(opts, c, r);
      ASSERT_EQ(views.size(), 13u);
      for (const auto& v : views) {
        const auto& m = v.camera.camera_to_world;
        const auto e = v.camera.centre();
        const double d[3] = {c[0] - e[0], c[1] - e[1], c[2] - e[2]};
        EXPECT_NEAR(std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), 3 * r, 1e-9);
        // The centre is straight ahead (camera z), the rotation is orthonormal and right-handed.
        EXPECT_NEAR(m[2] * d[0] + m[6] * d[1] + m[10] * d[2], 3 * r, 1e-9);
        const double det = m[0] * (m[5] * m[10] - m[6] * m[9]) - m[1] * (m[4] * m[10] - m[6] * m[8]) +
                           m[2] * (m[4] * m[9] - m[5] * m[8]);
        EXPECT_NEAR(det, 1.0, 1e-9);
        // The silhouette's half-angle fits inside the half-width.
        EXPECT_LT(r / std::sqrt(9 * r * r - r * r) * v.camera.fx, 50.0);
        const auto& l = v.light.position;
        const double ld = std::sqrt(std::pow(l[0] - c[0], 2) + std::pow(l[1] - c[1], 2) + std::pow(l[2] - c[2], 2));
        EXPECT_NEAR(ld, 3 * r, 1e-9);
        if (lights == den::RigLights::Point) {
          const double cosang = ((l[0] - c[0]) * -d[0] + (l[1] - c[1]) * -d[1] + (l[2] - c[2]) * -d[2]) / (9 * r * r);
          EXPECT_NEAR(std::acos(cosang) * 180 / M_PI, 30.0, 1e-6);
        }
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------------------
// Render

TEST(SynthRender, FlatQuadPixelMatchesTheClosedForm) {
  TempDir dir;
  const auto mesh = write_quads(dir, {{-1, 1, -1, 1, 0}});
  auto material = den::SynthMaterial::parse("red-plastic");
  auto scene = single_material_scene(mesh, material);
  for (auto type : {den::LightType::Colocated, den::LightType::Point}) {
    const std::array<double, 3> lp = {0.5, -0.3, 1.5};
    auto view = top_view(2.0, 16, 8.0, type, lp);
    auto image = den::render_view(scene.surface(), view.camera, view.light, den::RenderOptions().samples_per_pixel(1));
    for (auto [row, col] : {std::pair<int64_t, int64_t>{5, 9}, {8, 8}, {4, 11}}) {
      const auto d = pixel_ray(view.camera, row, col);
      const double t = 2.0 / -d[2];
      const std::array<double, 3> x = {t * d[0], t * d[1], 0.0};
      const auto l = type == den::LightType::Colocated ? view.camera.centre() : lp;
      const double lx[3] = {l[0] - x[0], l[1] - x[1], l[2] - x[2]};
      const double r = std::sqrt(lx[0] * lx[0] + lx[1] * lx[1] + lx[2] * lx[2]);
      // The quad's normal is +z, so the local frame is the world's (the BRDF is isotropic).
      auto wi = torch::tensor({{lx[0] / r, lx[1] / r, lx[2] / r}}, kF64);
      auto wo = torch::tensor({{-d[0], -d[1], -d[2]}}, kF64);
      auto expected = material.eval(wi, wo)[0] * (lx[2] / r) / (r * r);
      for (int c = 0; c < 3; ++c) {
        const double want = expected[c].item<double>(), got = image.radiance[row][col][c].item<double>();
        EXPECT_NEAR(got, want, 1e-4 * want) << "row " << row << " col " << col << " channel " << c;
      }
      EXPECT_EQ(image.coverage[row][col].item<float>(), 1.0f);
    }
  }
}

TEST(SynthRender, OccludedPartRendersZeroAndBackFacesRenderZero) {
  TempDir dir;
  // A floor and, above it, a small occluder; the light at (0.5, 0, 1) throws the occluder's shadow onto
  // x in [-0.7, -0.3], y in [-0.2, 0.2] of the floor. A third quad at x in [1.1, 1.4] faces away from the camera.
  const auto mesh = write_quads(dir, {{-1, 1, -1, 1, 0}, {-0.1, 0.1, -0.1, 0.1, 0.5}, {1.1, 1.4, -0.5, 0.5, 0, false}});
  auto scene = single_material_scene(mesh, den::SynthMaterial::parse("white-matte"));
  auto view = top_view(3.0, 64, 64.0, den::LightType::Point, {0.5, 0, 1});
  auto image = den::render_view(scene.surface(), view.camera, view.light, den::RenderOptions().samples_per_pixel(4));
  auto at = [&](double wx, double wy) {  // the pixel that sees floor point (wx, wy, 0)
    const int64_t col = static_cast<int64_t>(std::floor(64.0 * wx / 3.0 + 32.0));
    const int64_t row = static_cast<int64_t>(std::floor(64.0 * -wy / 3.0 + 32.0));
    return image.radiance[row][col];
  };
  EXPECT_EQ(at(-0.5, 0.0).abs().max().item<float>(), 0.0f);    // in the shadow
  EXPECT_EQ(at(-0.45, 0.1).abs().max().item<float>(), 0.0f);
  EXPECT_GT(at(0.5, 0.5).min().item<float>(), 0.0f);           // lit floor
  EXPECT_GT(at(0.0, 0.0).min().item<float>(), 0.0f);           // the occluder's lit top
  EXPECT_GT(at(-0.5, 0.6).min().item<float>(), 0.0f);          // beside the shadow
  EXPECT_EQ(at(1.25, 0.0).abs().max().item<float>(), 0.0f);    // back face
  const int64_t back_col = static_cast<int64_t>(std::floor(64.0 * 1.25 / 3.0 + 32.0));
  EXPECT_EQ(image.coverage[32][back_col].item<float>(), 0.0f);
}

// ---------------------------------------------------------------------------------------------------------
// The whole pipeline

den::SynthOptions small_options(const std::string& out) {
  return den::SynthOptions()
      .mesh(kSuzanne)
      .materials({"red-plastic", "blue-rubber", "gold-metal"})
      .views(4)
      .image_size(64)
      .texture_size(64)
      .samples_per_pixel(1)
      .out(out);
}

TEST(SynthPipeline, SmallSuzanneCaptureReadsBack) {
  REQUIRE_SHARED_FILE(kSuzanne);
  TempDir dir;
  const std::string out = dir.file("capture");
  auto result = den::synthesise(small_options(out).lights(den::RigLights::Point));
  EXPECT_EQ(result.views, 4);
  EXPECT_GT(result.intensity, 0.0);
  const auto scene = den::read_scene(result.scene);
  ASSERT_EQ(scene.images.size(), 4u);
  EXPECT_EQ(scene.ground_truth, "ground_truth.json");
  double brightest = 0;
  for (const auto& img : scene.images) {
    EXPECT_EQ(img.light.type, den::LightType::Point);
    EXPECT_DOUBLE_EQ(img.light.intensity[0], result.intensity);
    const auto exr = den::read_exr(scene.resolve(img.file));
    ASSERT_EQ(exr.pixels.size(0), 64);
    ASSERT_EQ(exr.pixels.size(1), 64);
    auto rgb = torch::stack({exr.channel("R"), exr.channel("G"), exr.channel("B")}, 2);
    auto png_file = scene.resolve(img.file);
    png_file.replace(png_file.size() - 3, 3, "png");
    const auto png = den::read_png(png_file);
    EXPECT_EQ(png.bit_depth, 16);
    EXPECT_LE((png.pixels - rgb).abs().max().item<float>(), 0.51f / 65535 + 1e-6f);
    EXPECT_GE(rgb.min().item<float>(), 0.0f);
    EXPECT_LE(rgb.max().item<float>(), 1.0f);
    brightest = std::max(brightest, rgb.max().item<double>());
  }
  EXPECT_NEAR(brightest, 0.9, 0.05);  // the peak plus the noise at the peak

  std::ifstream in(scene.resolve(scene.ground_truth));
  const auto gt = json::parse(in);
  EXPECT_EQ(gt["format"], "den-ground-truth");
  EXPECT_EQ(gt["version"], 1);
  EXPECT_EQ(gt["texture_size"], 64);
  ASSERT_EQ(gt["materials"].size(), 3u);
  for (const auto& m : gt["materials"]) {
    EXPECT_EQ(m["kind"], "analytic");
    ASSERT_EQ(m["ndf"]["theta_h"].size(), 90u);
    EXPECT_NEAR(m["ndf"]["theta_h"][89].get<double>(), M_PI / 2, 1e-12);
  }
  const auto map = den::read_exr(scene.resolve(gt["material_map"]));
  ASSERT_EQ(map.pixels.size(2), 3);
  auto sum = map.channel("m0") + map.channel("m1") + map.channel("m2");
  auto covered = den::read_png(scene.resolve(gt["coverage_map"])).pixels.select(2, 0) > 0.5;
  EXPECT_GT(covered.sum().item<int64_t>(), 100);
  EXPECT_LT((sum.masked_select(covered) - 1).abs().max().item<float>(), 1e-5f);
  EXPECT_EQ(sum.masked_select(covered.logical_not()).abs().max().item<float>(), 0.0f);
  for (const auto& a : gt["layout"]["area_fraction"]) EXPECT_GT(a.get<double>(), 0.02);
}

TEST(SynthPipeline, BadInputThrowsBeforeWritingAnything) {
  REQUIRE_SHARED_FILE(kSuzanne);
  TempDir dir;
  const std::string out = dir.file("capture");
  auto expect_nothing_written = [&](const den::SynthOptions& o, const std::string& needle) {
    try {
      den::synthesise(o);
      ADD_FAILURE() << "synthesise did not throw";
    } catch (const c10::Error& e) {
      EXPECT_NE(std::string(e.what_without_backtrace()).find(needle), std::string::npos) << e.what_without_backtrace();
    }
    EXPECT_FALSE(fs::exists(out + "/scene.json"));
    EXPECT_FALSE(fs::exists(out + "/images"));
  };
  expect_nothing_written(small_options(out).materials({"red-plastic", "chartreuse-goo"}), "chartreuse-goo");
  expect_nothing_written(small_options(out).mesh(dir.file("missing.gltf")), "missing.gltf");
  expect_nothing_written(small_options(out).views(0), "views");
  expect_nothing_written(small_options(out).samples_per_pixel(3), "samples_per_pixel");
}

}  // namespace
