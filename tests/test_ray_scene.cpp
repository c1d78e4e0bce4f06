// RayScene: occlusion of segments by a plane, closest hits against the analytic answer, visibility on a closed
// box, no self-intersection from the atlas of a convex mesh, argument checks, moves, and 1 vs 2 threads.
#include "test_support.h"

#include <den/scene/atlas.h>
#include <den/scene/ray_scene.h>

#include <ATen/Parallel.h>

#include <chrono>
#include <limits>
#include <vector>

namespace {

const std::string kRaySceneModels = std::string(DEN_SHARED_DIR) + "/data/gltf/";
const float kInf = std::numeric_limits<float>::infinity();

// A mesh of positions (3 per vertex) and triangles (3 per triangle); normals and uvs are not used by RayScene.
den::TriangleMesh triangles(const std::vector<float>& positions, const std::vector<int>& tri) {
  den::TriangleMesh m;
  m.positions = torch::tensor(positions).reshape({-1, 3});
  m.normals = torch::zeros_like(m.positions);
  m.uvs = torch::zeros({m.positions.size(0), 2});
  m.triangles = torch::tensor(tri, torch::kInt).reshape({-1, 3});
  return m;
}

// The closed cube [-0.5, 0.5]^3, outward counter-clockwise faces.
den::TriangleMesh cube() {
  std::vector<float> p;
  for (int i = 0; i < 8; ++i) p.insert(p.end(), {(i & 1) - 0.5f, ((i >> 1) & 1) - 0.5f, ((i >> 2) & 1) - 0.5f});
  return triangles(p, {0, 2, 1, 1, 2, 3, 4, 5, 6, 5, 7, 6, 0, 1, 4, 1, 5, 4,
                       2, 6, 3, 3, 6, 7, 0, 4, 2, 2, 4, 6, 1, 3, 5, 3, 7, 5});
}

torch::Tensor rows(std::vector<float> v) { return torch::tensor(v).reshape({-1, 3}); }

TEST(RayScenePlane, BlocksACrossingSegmentOnly) {
  const den::RayScene scene(triangles({-1, -1, 0, 1, -1, 0, 1, 1, 0, -1, 1, 0}, {0, 1, 2, 0, 2, 3}));
  EXPECT_NEAR(scene.scale(), std::sqrt(8.0), 1e-6);
  const auto origins = rows({0, 0, 1, 0, 0, 1, 0.5, 0.5, -2, 3, 0, 1, 0, 0, 1});
  const auto dirs = rows({0, 0, -1, 0, 0, -1, 0, 0, 1, 0, 0, -1, 0, 0, 1});
  const auto t_far = torch::tensor({2.0f, 0.5f, kInf, kInf, kInf});
  // Crossing; stopping short; directional from below; passing beside; pointing away.
  EXPECT_TRUE(torch::equal(scene.occluded(origins, dirs, t_far),
                           torch::tensor({true, false, true, false, false})));
  // t_near beyond the plane: nothing left to block.
  EXPECT_FALSE(scene.occluded(origins.slice(0, 0, 1), dirs.slice(0, 0, 1), t_far.slice(0, 0, 1), 1.5f)
                   .item<bool>());
  // More rays than one packet, not a multiple of 16: every lane is answered.
  const auto k = 1000;
  const auto x = torch::linspace(-2, 2, k);
  const auto many = torch::stack({x, torch::zeros({k}), torch::ones({k})}, 1);
  const auto down = rows({0, 0, -1}).expand({k, 3}).contiguous();
  EXPECT_TRUE(torch::equal(scene.occluded(many, down, torch::full({k}, 2.0f)), x.abs() < 1));
}

TEST(RaySceneIntersect, AnalyticDistanceAndBarycentrics) {
  const den::RayScene scene(triangles({0, 0, 0, 1, 0, 0, 0, 1, 0, 5, 5, 1, 6, 5, 1, 5, 6, 1}, {0, 1, 2, 3, 4, 5}));
  const float s = 1 / std::sqrt(3.0f);
  // Straight down onto (0.2, 0.3); obliquely onto the same point from (1.2, 1.3, 1); onto the second triangle
  // from below; and a miss.
  const auto origins = rows({0.2f, 0.3f, 2, 1.2f, 1.3f, 1, 5.25f, 5.5f, -1, 2, 2, 2});
  const auto dirs = rows({0, 0, -1, -s, -s, -s, 0, 0, 1, 0, 0, -1});
  const auto hits = scene.intersect(origins, dirs);
  EXPECT_TRUE(torch::equal(hits.hit, torch::tensor({true, true, true, false})));
  EXPECT_TRUE(torch::allclose(hits.t.slice(0, 0, 3), torch::tensor({2.0f, std::sqrt(3.0f), 2.0f}), 0, 1e-5));
  EXPECT_EQ(hits.t[3].item<float>(), kInf);
  EXPECT_TRUE(torch::equal(hits.triangle, torch::tensor({0, 0, 1, -1}, torch::kLong)));
  EXPECT_TRUE(torch::allclose(hits.barycentric, rows({0.5f, 0.2f, 0.3f, 0.5f, 0.2f, 0.3f, 0.25f, 0.25f, 0.5f, 0, 0, 0}),
                              0, 1e-5));
}

TEST(RaySceneBox, PointsOutsideAFaceSeeInFrontNotBehind) {
  const den::RayScene scene(cube());
  const int64_t k = 200;
  torch::manual_seed(3);
  const auto xy = torch::rand({k, 2}) * 0.98 - 0.49;
  const auto on_face = torch::cat({xy, torch::full({k, 1}, 0.5f)}, 1);  // on the +z face
  const auto up = rows({0, 0, 1}).expand({k, 3}).contiguous();
  const auto front = on_face + torch::rand({k, 3}) * 0.2 + rows({0, 0, 0.5f});
  const auto behind = on_face - rows({0, 0, 2});
  EXPECT_TRUE(scene.visible_points(on_face, up, front).all().item<bool>());
  EXPECT_FALSE(scene.visible_points(on_face, up, behind).any().item<bool>());
  EXPECT_TRUE(scene.visible_directions(on_face, up, rows({0.3f, 0.1f, 0.9f})).all().item<bool>());
  EXPECT_FALSE(scene.visible_directions(on_face, up, rows({0, 0, -1})).any().item<bool>());
  // Beyond the +x face: hidden below the face's plane (the origin goes inside and the ray meets the +x face),
  // seen above it (the ray passes over the box).
  EXPECT_FALSE(scene.visible_points(on_face, up, rows({1, 0, 0.4f}).expand({k, 3}).contiguous()).any().item<bool>());
  EXPECT_TRUE(scene.visible_points(on_face, up, rows({1, 0, 0.6f}).expand({k, 3}).contiguous()).all().item<bool>());
  // From inside the box, a target on a face is seen (the segment stops short of the target's own surface), one
  // outside is not.
  const auto centre = torch::zeros({1, 3});
  EXPECT_TRUE(scene.visible_points(centre, rows({0, 0, 1}), rows({0.5f, 0.4f, 0.2f})).item<bool>());
  EXPECT_FALSE(scene.visible_points(centre, rows({0, 0, 1}), rows({1, 0.4f, 0.2f})).item<bool>());
}

TEST(RaySceneSelfIntersection, ConvexMeshAtlasSeesAlongItsNormals) {
  const std::string path = kRaySceneModels + "BoxTextured/BoxTextured.gltf";  // Box.gltf's cube, with TEXCOORD_0
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "glTF model not found at " << path << ": skipping";
  auto mesh = den::load_gltf(path);
  // Its faces sit on the tiles u in [0, 1], ..., [5, 6] (each shows the whole texture): squeezed into [0, 1] so
  // that every face has its own texels.
  mesh.uvs.select(1, 0).div_(6);
  const den::RayScene scene(mesh);
  const auto atlas = den::rasterise_atlas(mesh, 256);
  ASSERT_GT(atlas.n_p(), 30000);
  EXPECT_EQ(atlas.overlapping, 0);
  EXPECT_EQ(std::get<0>(at::_unique(atlas.triangle)).numel(), 12);  // all six faces
  const auto far = atlas.position + 10 * atlas.normal;
  const int64_t point_failures =
      scene.visible_points(atlas.position, atlas.normal, far).logical_not().sum().item<int64_t>();
  const int64_t dir_failures =
      scene.visible_directions(atlas.position, atlas.normal, atlas.normal).logical_not().sum().item<int64_t>();
  EXPECT_EQ(point_failures, 0);
  EXPECT_EQ(dir_failures, 0);
  // And the other way: through the box, every texel is hidden.
  EXPECT_EQ(scene.visible_directions(atlas.position, atlas.normal, -atlas.normal).sum().item<int64_t>(), 0);
}

TEST(RaySceneErrors, ShapesAndDtypesAreNamed) {
  const den::RayScene scene(cube());
  const auto& expect_message = den::test::expect_error_with;
  const auto o = torch::zeros({4, 3}), d = rows({0, 0, 1}).expand({4, 3}).contiguous();
  const auto t = torch::ones({4});
  expect_message([&] { scene.occluded(o.to(torch::kDouble), d, t); }, {"origins", "float32"});
  expect_message([&] { scene.occluded(o, d.slice(0, 0, 3), t); }, {"directions", "[k, 3]", "k = 4"});
  expect_message([&] { scene.occluded(o, d, torch::ones({4, 1})); }, {"t_far", "[k]"});
  expect_message([&] { scene.intersect(o, d * NAN); }, {"directions", "NaN"});
  expect_message([&] { scene.visible_points(o, d, torch::zeros({4, 2})); }, {"targets", "[k, 3]"});
  expect_message([&] { scene.visible_directions(o, d, torch::zeros({2, 3})); }, {"directions", "k = 4"});
  auto bad = cube();
  bad.triangles[0][0] = 8;
  expect_message([&] { den::RayScene s(bad); }, {"triangles", "[0, 8)"});
}

TEST(RaySceneMove, MovedSceneAnswersAndTheOldOneRefuses) {
  den::RayScene a(cube());
  den::RayScene b(std::move(a));
  const auto o = rows({0, 0, 2}), d = rows({0, 0, -1});
  EXPECT_TRUE(b.occluded(o, d, torch::tensor({kInf})).item<bool>());
  EXPECT_THROW(a.occluded(o, d, torch::tensor({kInf})), c10::Error);  // NOLINT(bugprone-use-after-move)
  a = std::move(b);
  EXPECT_TRUE(a.intersect(o, d).hit.item<bool>());
}

TEST(RaySceneThreads, TwoThreadsAgreeWithOne) {
  const std::string path = kRaySceneModels + "DamagedHelmet/DamagedHelmet.glb";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "glTF model not found at " << path << ": skipping";
  const den::RayScene scene(den::load_gltf(path));
  const int64_t k = 200000;
  torch::manual_seed(11);
  const auto origins = torch::rand({k, 3}) * 3 - 1.5;
  const auto dirs = torch::nn::functional::normalize(torch::randn({k, 3}),
                                                     torch::nn::functional::NormalizeFuncOptions().dim(1));
  const auto t_far = torch::rand({k}) * 3;
  const int threads = at::get_num_threads();
  std::vector<torch::Tensor> results;
  for (int n : {1, 2}) {
    at::set_num_threads(n);
    scene.occluded(origins.slice(0, 0, 1000), dirs.slice(0, 0, 1000), t_far.slice(0, 0, 1000));  // warm the pool
    const auto start = std::chrono::steady_clock::now();
    results.push_back(scene.occluded(origins, dirs, t_far));
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::cout << "[ info ] " << n << " thread(s): " << k / s / 1e6 << " M occlusion rays/s (random rays, "
              << "DamagedHelmet; noisy when other processes share the cores)\n";
  }
  at::set_num_threads(threads);
  EXPECT_TRUE(torch::equal(results[0], results[1]));
  const double share = results[0].to(torch::kDouble).mean().item<double>();
  EXPECT_GT(share, 0.05);
  EXPECT_LT(share, 0.95);
}

}  // namespace
