// scene.json and gathering a mesh capture into texture space: the camera convention and bilinear sampling against
// an image whose values are a known linear function of the pixel coordinates, irradiance and cosines against the
// closed form, camera and light visibility against an occluder placed where the answer is known, and bad input.
#include "gltf_test_support.h"
#include "test_support.h"

#include <den/io/exr.h>
#include <den/scene/gather.h>
#include <den/scene/scene_description.h>

#include <cmath>

namespace {

using den::test::TempDir;

// A quad in z = 0 over [-1, 1]^2 facing +z, with uv = ((x + 1) / 2 * 0.5, (1 - y) / 2 * 0.5) (the top-left
// quarter of the atlas); optionally a small occluder quad at z = 1.5 over [-0.3, 0.3]^2 in the opposite quarter.
void write_quads(const std::string& path, bool occluder) {
  std::vector<float> p = {-1, -1, 0, 1, -1, 0, 1, 1, 0, -1, 1, 0};
  std::vector<float> uv = {0, 0.5f, 0.5f, 0.5f, 0.5f, 0, 0, 0};
  std::vector<uint32_t> idx = {0, 1, 2, 0, 2, 3};
  if (occluder) {
    const float s = 0.3f, z = 1.5f;
    p.insert(p.end(), {-s, -s, z, s, -s, z, s, s, z, -s, s, z});
    uv.insert(uv.end(), {0.5f, 1, 1, 1, 1, 0.5f, 0.5f, 0.5f});
    idx.insert(idx.end(), {4, 5, 6, 4, 6, 7});
  }
  den::test::write_triangle_gltf(path, p, uv, idx);
}

constexpr int64_t kSize = 64;
constexpr double kF = 40, kC = 32, kDist = 3;

// A camera at (0, 0, 3) looking down -z (OpenCV: x right = +x, y down = -y, z forward = -z).
den::SceneImage image_at(const std::string& file, den::LightType type) {
  den::SceneImage im;
  im.file = file;
  im.camera.width = im.camera.height = kSize;
  im.camera.fx = im.camera.fy = kF;
  im.camera.cx = im.camera.cy = kC;
  im.camera.camera_to_world = {1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, kDist, 0, 0, 0, 1};
  im.light.type = type;
  im.light.intensity = {2, 3, 4};
  im.light.position = {1, 0, 3};
  return im;
}

// value(col + 0.5, row + 0.5) = linear function of the pixel coordinates, per channel.
torch::Tensor ramp_value(const torch::Tensor& u, const torch::Tensor& v) {
  return torch::stack({0.1 + 0.002 * u + 0.001 * v, 0.2 + 0.001 * u, 0.3 + 0.003 * v}, -1);
}

void write_ramp(const std::string& path, int64_t size = kSize) {
  auto c = torch::arange(size, torch::kFloat64) + 0.5;
  auto grid = torch::meshgrid({c, c}, "ij");
  den::write_exr(path, ramp_value(grid[1], grid[0]).to(torch::kFloat32), {"R", "G", "B"});
}

std::string write_scene(const TempDir& dir, den::LightType type, bool occluder) {
  write_quads(dir.file("quads.gltf"), occluder);
  write_ramp(dir.file("ramp.exr"));
  den::SceneDescription s;
  s.mesh = "quads.gltf";
  s.images = {image_at("ramp.exr", type)};
  den::write_scene(s, dir.file("scene.json"));
  return dir.file("scene.json");
}

// Index of the kept texel nearest to world point (x, y, 0).
int64_t texel_near(const den::TextureCapture& t, double x, double y) {
  auto d = (t.atlas.position - torch::tensor({x, y, 0.0}).to(torch::kFloat32)).norm(2, 1);
  return d.argmin().item<int64_t>();
}

TEST(SceneDescription, WritesAndReadsBackEveryField) {
  TempDir dir;
  den::SceneDescription s;
  s.mesh = "m.glb";
  s.ground_truth = "gt.json";
  auto im = image_at("a.png", den::LightType::Point);
  im.transfer = den::Transfer::Srgb;
  im.exposure = 2.5;
  s.images = {im, image_at("b.exr", den::LightType::Colocated)};
  den::write_scene(s, dir.file("scene.json"));
  const auto r = den::read_scene(dir.file("scene.json"));
  ASSERT_EQ(r.images.size(), 2u);
  EXPECT_EQ(r.mesh, "m.glb");
  EXPECT_EQ(r.ground_truth, "gt.json");
  EXPECT_EQ(r.images[0].transfer, den::Transfer::Srgb);
  EXPECT_EQ(r.images[0].exposure, 2.5);
  EXPECT_EQ(r.images[0].light.type, den::LightType::Point);
  EXPECT_EQ(r.images[0].light.position[0], 1.0);
  EXPECT_EQ(r.images[0].light.intensity[2], 4.0);
  EXPECT_EQ(r.images[1].light.type, den::LightType::Colocated);
  EXPECT_EQ(r.images[1].camera.camera_to_world, im.camera.camera_to_world);
  EXPECT_EQ(r.images[1].camera.fx, kF);
  EXPECT_EQ(r.resolve("m.glb"), (dir.path / "m.glb").string());
}

// Rewrite one field of a valid scene.json and expect read_scene to name it.
void expect_field_error(const std::string& field_path, const nlohmann::json& value, const std::string& part) {
  TempDir dir;
  den::SceneDescription s;
  s.mesh = "m.glb";
  s.images = {image_at("a.exr", den::LightType::Colocated)};
  den::write_scene(s, dir.file("scene.json"));
  std::ifstream in(dir.file("scene.json"));
  auto j = nlohmann::json::parse(in);
  j[nlohmann::json::json_pointer(field_path)] = value;
  den::test::write_text(dir.file("scene.json"), j.dump());
  try {
    den::read_scene(dir.file("scene.json"));
    ADD_FAILURE() << "no error for " << field_path << " = " << value.dump();
  } catch (const c10::Error& e) {
    const std::string msg = e.what_without_backtrace();
    EXPECT_NE(msg.find("scene.json"), std::string::npos) << msg;
    EXPECT_NE(msg.find(part), std::string::npos) << msg;
  }
}

TEST(SceneDescription, NamesTheBadField) {
  expect_field_error("/images/0/camera/fx", 0, "images[0].camera.fx: expected a positive number");
  expect_field_error("/images/0/camera/width", "512", "images[0].camera.width: expected an integer");
  expect_field_error("/images/0/light/type", "spot", "images[0].light.type: expected one of");
  expect_field_error("/images/0/camera/camera_to_world/0", 2.0, "images[0].camera.camera_to_world: expected a rigid");
  expect_field_error("/images/0/light/intensity", nlohmann::json::array({1, 2}), "images[0].light.intensity");
  expect_field_error("/images", nlohmann::json::array(), "images: expected at least one image");
  expect_field_error("/mesh", 3, "mesh: expected a string");
}

TEST(Gather, ProjectsAndSamplesBilinearlyInTheOpenCvConvention) {
  TempDir dir;
  const auto t = den::gather_scene(den::read_scene(write_scene(dir, den::LightType::Colocated, false)),
                                   den::GatherOptions().texture_size(32).min_observations(1));
  ASSERT_EQ(t.obs.m(), 1);
  EXPECT_TRUE(t.brdf.colocated());
  ASSERT_EQ(t.obs.P.size(2), 1);
  auto X = t.atlas.position.to(torch::kFloat64);
  auto dz = kDist - X.select(1, 2);
  auto u = X.select(1, 0) / dz * kF + kC, v = -X.select(1, 1) / dz * kF + kC;  // y down, z = 3 - Z forward
  auto M = t.obs.M.select(1, 0);
  ASSERT_GT(M.sum().item<int64_t>(), 200);  // the quad's quarter of a 32^2 atlas, minus nothing: all seen
  auto expected = ramp_value(u, v).index({M});
  auto got = t.obs.I.select(1, 0).index({M}).to(torch::kFloat64);
  EXPECT_LT((got - expected).abs().max().item<double>(), 1e-5);
  // Irradiance Phi / r^2 and cosine o.n = i.n = 3 / r of a co-located light.
  auto r2 = (X * X).sum(1) - 2 * kDist * X.select(1, 2) + kDist * kDist;
  auto L = t.obs.L.select(1, 0).to(torch::kFloat64);
  EXPECT_LT((L.select(1, 2) - 4.0 / r2).abs().max().item<double>(), 1e-5);
  EXPECT_LT((t.obs.P.select(1, 0).select(1, 0).to(torch::kFloat64) - kDist / r2.sqrt()).index({M}).abs().max().item<double>(),
            1e-5);
}

TEST(Gather, OccludedTexelsAreNotSeenAndShadowedOnesNotLit) {
  TempDir dir;
  const auto scene = den::read_scene(write_scene(dir, den::LightType::Point, true));
  const auto opts = den::GatherOptions().texture_size(64).min_observations(1);
  const auto t = den::gather_scene(scene, opts);
  ASSERT_FALSE(t.brdf.colocated());
  ASSERT_TRUE(t.obs.V.defined());
  // Behind the occluder as the camera sees it (|x|, |y| < 0.6 on the big quad): not seen, so with one image
  // not kept at all.
  auto hidden_region = [](const den::TextureCapture& c) {
    const auto& X = c.atlas.position;
    return ((X.select(1, 0).abs() < 0.55) & (X.select(1, 1).abs() < 0.55) & (X.select(1, 2).abs() < 1e-3) &
            c.obs.M.select(1, 0)).sum().item<int64_t>();
  };
  EXPECT_EQ(hidden_region(t), 0);
  EXPECT_GT(t.dropped_texels.numel(), 0);
  const int64_t open = texel_near(t, 0.8, 0.8), shadowed = texel_near(t, -0.85, 0.0);
  EXPECT_TRUE(t.obs.M[open][0].item<bool>());
  EXPECT_EQ(t.obs.V[open][0].item<float>(), 1.0f);
  // Seen, but the occluder stands between it and the light at (1, 0, 3).
  EXPECT_TRUE(t.obs.M[shadowed][0].item<bool>());
  EXPECT_EQ(t.obs.V[shadowed][0].item<float>(), 0.0f);
  // At the shadow's edge a texel's footprint pixels are partly lit, as the photograph's pixels there average
  // lit and shadowed surface: V strictly between 0 and 1, for a thin band of texels only.
  auto seen_v = t.obs.V.select(1, 0).masked_select(t.obs.M.select(1, 0));
  const int64_t partial = ((seen_v > 0.01) & (seen_v < 0.99)).sum().item<int64_t>();
  EXPECT_GT(partial, 0);
  EXPECT_LT(partial, seen_v.numel() / 5) << partial << " of " << seen_v.numel();
  EXPECT_GT(t.stats.shadow_rays, 0);
  EXPECT_GT(t.stats.camera_rays, 0);
  // Without visibility the hidden texel counts as seen and the shadowed one as lit.
  const auto off = den::gather_scene(scene, den::GatherOptions(opts).visibility(false));
  EXPECT_FALSE(off.obs.V.defined());
  EXPECT_GT(hidden_region(off), 100);
  EXPECT_EQ(off.dropped_texels.numel(), 0);
}

void expect_gather_error(const std::string& scene_path, const std::vector<std::string>& parts) {
  den::test::expect_error_with(
      [&] { den::gather_scene(den::read_scene(scene_path), den::GatherOptions().texture_size(16).min_observations(1)); },
      parts);
}

TEST(Gather, BadImagesAndCamerasNameTheFileAndField) {
  TempDir dir;
  const std::string path = write_scene(dir, den::LightType::Colocated, false);
  auto scene = den::read_scene(path);
  // Wrong size.
  write_ramp(dir.file("ramp.exr"), 48);
  expect_gather_error(path, {"images[0].file", "ramp.exr", "48 x 48", "64 x 64"});
  // NaN pixels.
  auto bad = torch::full({kSize, kSize, 3}, 0.5f);
  bad[3][4][1] = std::nanf("");
  den::write_exr(dir.file("ramp.exr"), bad, {"R", "G", "B"});
  expect_gather_error(path, {"images[0].file", "NaN"});
  // Missing.
  std::filesystem::remove(dir.file("ramp.exr"));
  expect_gather_error(path, {"images[0].file", "missing"});
  // A camera looking away, with the mesh behind it.
  write_ramp(dir.file("ramp.exr"));
  scene.images[0].camera.camera_to_world = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, kDist, 0, 0, 0, 1};
  den::write_scene(scene, dir.file("scene.json"));
  expect_gather_error(path, {"images[0].camera.camera_to_world", "behind the camera"});
}

TEST(Gather, UnderObservedTexelsAreReportedNotKept) {
  TempDir dir;
  const auto scene = den::read_scene(write_scene(dir, den::LightType::Colocated, true));
  const auto all = den::gather_scene(scene, den::GatherOptions().texture_size(32).min_observations(1));
  // One image: nothing is seen twice, so a gather that needs two keeps nothing and says so.
  EXPECT_THROW(den::gather_scene(scene, den::GatherOptions().texture_size(32).min_observations(2)), c10::Error);
  EXPECT_GT(all.dropped_texels.numel(), 0);  // the hidden ones behind the occluder
  EXPECT_EQ(all.dropped_texels.numel() + all.atlas.n_p(), all.stats.covered_texels);
}

}  // namespace

namespace {

// docs/design.md 9: I^ = V rho L (i.n), and DM compares rho~ = I / (V L (i.n)) only where V > 0.
TEST(PrepareVisibility, ScalesTheRadianceAndKeepsShadowedObservationsOutOfDm) {
  den::Observations obs;
  obs.I = torch::full({1, 3, 3}, 0.2, torch::kFloat64);
  obs.P = torch::full({1, 3, 1}, 0.5, torch::kFloat64);
  obs.L = torch::full({1, 3, 3}, 2.0, torch::kFloat64);
  obs.M = torch::ones({1, 3}, torch::kBool);
  obs.V = torch::tensor({{1.0, 0.5, 0.0}}, torch::kFloat64);
  const auto p = den::test::prepared(obs);
  auto radiance = p.radiance.select(2, 0)[0];
  EXPECT_DOUBLE_EQ(radiance[0].item<double>(), 1.0);   // L (i.n) = 2 * 0.5
  EXPECT_DOUBLE_EQ(radiance[1].item<double>(), 0.5);   // half the light reaches the point
  EXPECT_DOUBLE_EQ(radiance[2].item<double>(), 0.0);
  EXPECT_DOUBLE_EQ(p.rho_obs[0][1][0].item<double>(), 0.2 / 0.5);
  EXPECT_GT(p.dm_weight[0][1].item<double>(), 0.0);
  EXPECT_EQ(p.dm_weight[0][2].item<double>(), 0.0);  // in full shadow rho~ is undefined: DM leaves it out
  EXPECT_TRUE(p.mask[0][2].item<bool>());              // ... but RP still scores it (it renders 0)
  obs.V = torch::tensor({{1.0, 1.5, 0.0}}, torch::kFloat64);
  EXPECT_THROW(den::test::prepared(obs), c10::Error);
}

}  // namespace
