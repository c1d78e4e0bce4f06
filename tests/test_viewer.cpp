// The exported glTF checked by the real tools: the Khronos glTF Validator (examples/viewer/validate.mjs)
// reports no errors on files write_glb makes, and the viewer page (three.js) rendered by headless Chromium
// (examples/viewer/screenshot.mjs) shows the object where den's own camera rays see it.
//
// Measures, for a unit sphere (base colour texture uniform linear (0.8, 0.3, 0.2), dielectric, roughness 0.5) seen
// by a 200 x 150 pinhole camera with an off-centre principal point from a general pose:
//   silhouette IoU = |S_chromium & S_den| / |S_chromium | S_den| over pixels, S_chromium = screenshot alpha > 0.5,
//   S_den = pixels whose centre ray hits the mesh (den::RayScene::intersect); required >= 0.95;
//   unlit (the base colour texture only): the mean screenshot colour over S_chromium & S_den is the sRGB encoding
//   of the base colour within 2/255 per channel;
//   neutral (three's RoomEnvironment, Khronos PBR Neutral tone mapping): the mean colour depends on the environment,
//   so it is bounded by what was measured: each channel within 0.1 of the unlit mean (measured with
//   Debian's chromium 156 / SwiftShader and three 0.187.0: (0.956, 0.643, 0.552) against (0.906, 0.584, 0.486),
//   0.066 at most), channels in the base colour's order.
// The tests skip, saying what is missing, without node, the viewer's node_modules (npm ci --prefix
// examples/viewer) or chromium (scripts/setup.sh installs all three).
#include <gtest/gtest.h>

#include <den/export/ggx_fit.h>
#include <den/export/gltf_writer.h>
#include <den/io/display.h>
#include <den/io/png.h>
#include <den/scene/ray_scene.h>

#include "test_support.h"
#include "mesh_test_support.h"
#include "viewer_test_support.h"

#include <nlohmann/json.hpp>

#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <sys/wait.h>

namespace {

namespace fs = std::filesystem;


// A pinhole camera (den's scene.json form) at `eye` looking at the origin, OpenCV axes (x right, y down, z forward).
nlohmann::json look_at_camera(int64_t width, int64_t height, double f, double cx, double cy, std::array<double, 3> eye) {
  auto normalise = [](std::array<double, 3> v) {
    const double n = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    return std::array<double, 3>{v[0] / n, v[1] / n, v[2] / n};
  };
  auto cross = [](std::array<double, 3> a, std::array<double, 3> b) {
    return std::array<double, 3>{a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
  };
  const auto z = normalise({-eye[0], -eye[1], -eye[2]});
  const auto x = normalise(cross(z, {0, 1, 0}));
  const auto y = cross(z, x);
  return {{"width", width}, {"height", height}, {"fx", f}, {"fy", f}, {"cx", cx}, {"cy", cy},
          {"camera_to_world", {x[0], y[0], z[0], eye[0], x[1], y[1], z[1], eye[1], x[2], y[2], z[2], eye[2], 0, 0, 0, 1}}};
}

// den's coverage of the camera's pixels: [H, W] bool, the centre ray of each pixel hits the mesh.
torch::Tensor den_silhouette(const den::TriangleMesh& mesh, const nlohmann::json& cam) {
  const int64_t W = cam["width"], H = cam["height"];
  const double fx = cam["fx"], fy = cam["fy"], cx = cam["cx"], cy = cam["cy"];
  auto c2w = torch::tensor(cam["camera_to_world"].get<std::vector<double>>(), torch::kFloat64).reshape({4, 4});
  auto rows = torch::arange(H, torch::kFloat64).view({H, 1}).expand({H, W}) + 0.5;
  auto cols = torch::arange(W, torch::kFloat64).view({1, W}).expand({H, W}) + 0.5;
  auto d = torch::stack({(cols - cx) / fx, (rows - cy) / fy, torch::ones({H, W}, torch::kFloat64)}, 2).reshape({-1, 3});
  auto world = torch::matmul(d, c2w.narrow(0, 0, 3).narrow(1, 0, 3).t());
  world = world / world.norm(2, 1, true);
  auto origins = c2w.narrow(0, 0, 3).select(1, 3).view({1, 3}).expand({H * W, 3});
  den::RayScene scene(mesh);
  auto hits = scene.intersect(origins.to(torch::kFloat32).contiguous(), world.to(torch::kFloat32).contiguous());
  return hits.hit.view({H, W});
}


den::GltfAsset uniform_sphere_asset(const torch::Tensor& base_color) {
  den::GltfAsset a;
  a.mesh = den::test::uv_sphere(48, 96);
  a.base_color = base_color.view({1, 1, 3}).expand({8, 8, 3}).contiguous();
  a.metallic_roughness = torch::tensor({0.0f, 0.5f, 0.0f}).view({1, 1, 3}).expand({8, 8, 3}).contiguous();
  a.den = {{"note", "test sphere"}};
  return a;
}

}  // namespace

TEST(GltfViewer, ValidatorReportsNoErrorsOnDenGlb) {
  const auto missing = missing_tools(false);
  if (!missing.empty()) GTEST_SKIP() << missing;
  den::test::TempDir dir("gltf_viewer");
  // A model's export: two bases (GGX 0.2 dielectric, a metal), weights on a 16 x 16 texture of a sphere.
  const int64_t n_s = 90;
  auto B = torch::zeros({n_s + 1, 2, 3}, torch::kFloat64);
  B.narrow(0, 0, n_s).select(1, 0).copy_(den::ggx_tables(n_s, torch::tensor({0.2}, torch::kFloat64)).t().expand({n_s, 3}));
  B.narrow(0, 0, n_s).select(1, 1).copy_(10 * den::ggx_tables(n_s, torch::tensor({0.05}, torch::kFloat64)).t().expand({n_s, 3}));
  B[n_s][0] = torch::tensor({0.6, 0.4, 0.2}, torch::kFloat64);
  auto bases = den::basis_materials(B, torch::full({2}, 0.04, torch::kFloat64));
  auto z = torch::rand({16, 16, 2});
  z = z / z.sum(2, true);
  auto tex = den::material_textures(bases, z);
  den::GltfAsset a;
  a.mesh = den::test::uv_sphere(12, 24);
  a.base_color = tex.base_color;
  a.metallic_roughness = tex.metallic_roughness;
  nlohmann::json fits = nlohmann::json::array();
  for (const auto& b : bases) fits.push_back({{"alpha", b.fit.alpha}, {"error", b.fit.relative_error}, {"metallic", b.metallic}});
  a.den = {{"n_s", n_s}, {"n_c", 2}, {"fits", fits}};
  a.den_tensors["basis"] = B;
  a.den_tensors["weights"] = z;
  a.den_tensors["uncovered"] = torch::zeros({0, 2}, torch::kInt64);  // empty: no bufferView
  a.den_tensors["f0"] = torch::tensor(0.04, torch::kFloat64);        // 0-d
  const auto glb = dir.file("model.glb");
  den::write_glb(glb, a);
  // And a normal-map capture's quad with a normal texture.
  den::GltfAsset q;
  q.mesh = den::quad_mesh(16, 16);
  q.base_color = tex.base_color;
  q.metallic_roughness = tex.metallic_roughness;
  q.normal_texture = torch::tensor({0.0f, 0.0f, 1.0f}).repeat({16, 16, 1});
  const auto quad = dir.file("quad.glb");
  den::write_glb(quad, q);
  for (const auto& file : {glb, quad}) {
    const auto r = run("node " + quoted(viewer_dir() + "/validate.mjs") + " " + quoted(file));
    std::printf("  gltf-validator: %s", r.out.c_str());
    EXPECT_EQ(r.status, 0) << r.out;
    const auto summary = nlohmann::json::parse(r.out.substr(0, r.out.find('\n')));
    EXPECT_EQ(summary["numErrors"], 0);
    EXPECT_EQ(summary["numWarnings"], 0);
  }
  // The validator does report errors: a file with a broken index accessor fails.
  const auto broken = dir.file("broken.glb");
  {
    std::ifstream in(glb, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const auto at = bytes.find("\"componentType\":5125");
    ASSERT_NE(at, std::string::npos);
    bytes.replace(at, 20, "\"componentType\":5126");  // FLOAT indices: invalid
    std::ofstream(broken, std::ios::binary) << bytes;
  }
  const auto r = run("node " + quoted(viewer_dir() + "/validate.mjs") + " " + quoted(broken) + " 2>/dev/null");
  EXPECT_EQ(r.status, 1) << r.out;
}

TEST(GltfViewer, ChromiumRenderMatchesDenSilhouetteAndColour) {
  const auto missing = missing_tools(true);
  if (!missing.empty()) GTEST_SKIP() << missing;
  den::test::TempDir dir("gltf_viewer");
  const auto base = torch::tensor({0.8f, 0.3f, 0.2f});
  const auto asset = uniform_sphere_asset(base);
  const auto glb = dir.file("sphere.glb");
  den::write_glb(glb, asset);
  const auto cam = look_at_camera(200, 150, 230.0, 92.0, 80.0, {1.2, 0.9, 3.4});
  const auto camera_file = dir.file("camera.json");
  den::test::write_text(camera_file, cam.dump());
  const auto truth = den_silhouette(asset.mesh, cam);
  const double covered = truth.to(torch::kFloat64).mean().item<double>();
  ASSERT_GT(covered, 0.1);
  ASSERT_LT(covered, 0.9);  // the whole silhouette is in view

  const auto expected = den::linear_to_srgb(base);
  const auto unlit = screenshot(glb, camera_file, dir.file("unlit.png"), "unlit");
  ASSERT_TRUE(unlit.mask.defined());
  const double iou_unlit = iou(unlit.mask, truth);
  auto both = (unlit.mask & truth).unsqueeze(2).to(torch::kFloat32);
  auto mean_unlit = (unlit.rgb * both).sum(std::vector<int64_t>{0, 1}) / both.sum();
  const double err_unlit = (mean_unlit - expected).abs().max().item<double>();
  std::printf("  unlit: IoU %.4f (%lld den pixels), mean colour (%.4f, %.4f, %.4f), expected (%.4f, %.4f, %.4f), "
              "max error %.2f/255, %.1f s\n",
              iou_unlit, static_cast<long long>(truth.sum().item<int64_t>()), mean_unlit[0].item<float>(),
              mean_unlit[1].item<float>(), mean_unlit[2].item<float>(), expected[0].item<float>(),
              expected[1].item<float>(), expected[2].item<float>(), err_unlit * 255, unlit.seconds);
  EXPECT_GE(iou_unlit, 0.95);
  EXPECT_LE(err_unlit, 2.0 / 255);

  const auto lit = screenshot(glb, camera_file, dir.file("neutral.png"), "neutral");
  ASSERT_TRUE(lit.mask.defined());
  const double iou_lit = iou(lit.mask, truth);
  auto both_lit = (lit.mask & truth).unsqueeze(2).to(torch::kFloat32);
  auto mean_lit = (lit.rgb * both_lit).sum(std::vector<int64_t>{0, 1}) / both_lit.sum();
  std::printf("  neutral: IoU %.4f, mean colour (%.4f, %.4f, %.4f), %.1f s\n", iou_lit, mean_lit[0].item<float>(),
              mean_lit[1].item<float>(), mean_lit[2].item<float>(), lit.seconds);
  if (const char* keep = std::getenv("DEN_VIEWER_KEEP")) {  // a folder to keep the pictures in, for a person
    for (const char* f : {"sphere.glb", "camera.json", "unlit.png", "neutral.png"})
      fs::copy_file(dir.file(f), fs::path(keep) / f, fs::copy_options::overwrite_existing);
  }
  EXPECT_GE(iou_lit, 0.95);
  EXPECT_LE((mean_lit - mean_unlit).abs().max().item<double>(), 0.1);
  EXPECT_GT(mean_lit[0].item<float>(), mean_lit[1].item<float>());
  EXPECT_GT(mean_lit[1].item<float>(), mean_lit[2].item<float>());
}
