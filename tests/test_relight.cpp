// den relight: the texture lookups it renders a mesh fit through, the mesh renderer under an environment, the
// general form of a co-located model, and run_relight end to end on the built-in capture (a normal map), which
// needs no shared data: its held-out lights come back at den fit's held-out PSNR, and bad input is refused before
// anything is written.
#include "mesh_test_support.h"
#include "test_support.h"

#include <den/brdf/microfacet.h>
#include <den/brdf/ndf_table.h>
#include <den/io/exr.h>
#include <den/io/png.h>
#include <den/render/tabulated_surface.h>
#include <den/scene/atlas_fill.h>
#include <den/train/app/relight.h>
#include <den/train/app/run.h>
#include <den/util/tensor_options.h>

#include <filesystem>
#include <fstream>

namespace {

namespace fs = std::filesystem;
using den::kF64;

TEST(TextureMap, GivenTexelsReadBackAtTheirCentresAndDilationFillsTheRest) {
  const int64_t S = 8;
  auto texel = torch::tensor({9, 10, 17, 18}, torch::kInt64);  // a 2 x 2 block at rows 1-2, cols 1-2
  auto values = torch::tensor({{1.0, 0.0}, {0.0, 1.0}, {0.5, 0.5}, {0.25, 0.75}}, kF64);
  den::TextureMap map(S, texel, values, -1);
  EXPECT_TRUE(map.filled().all().item<bool>());
  EXPECT_GT(map.rings(), 0);
  // Centres of texels (row 1, col 1) and (row 2, col 2): uv = ((col + 0.5) / S, (row + 0.5) / S).
  auto uv = torch::tensor({{1.5 / S, 1.5 / S}, {2.5 / S, 2.5 / S}, {1.5 / S + 1.0, 1.5 / S - 2.0}}, kF64);
  auto got = map.sample(uv);
  EXPECT_TRUE(torch::allclose(got[0], values[0], 0, 1e-12));
  EXPECT_TRUE(torch::allclose(got[1], values[3], 0, 1e-12));
  EXPECT_TRUE(torch::allclose(got[2], values[0], 0, 1e-12));  // REPEAT wrap
  // Halfway between two given texels: their mean.
  auto mid = map.sample(torch::tensor({{2.0 / S, 1.5 / S}}, kF64));
  EXPECT_TRUE(torch::allclose(mid[0], (values[0] + values[1]) / 2, 0, 1e-12));
  // Without padding, a lookup far from every given texel finds nothing.
  den::TextureMap bare(S, texel, values, 0);
  torch::Tensor found;
  bare.sample(torch::tensor({{6.5 / S, 6.5 / S}}, kF64), &found);
  EXPECT_FALSE(found[0].item<bool>());
}

TEST(TextureMap, RefusesDuplicateOutOfRangeAndNonFiniteTexels) {
  auto v = torch::ones({2, 1}, kF64);
  den::test::expect_error_with([&] { den::TextureMap(4, torch::tensor({3, 3}, torch::kInt64), v, 0); }, {"distinct"});
  den::test::expect_error_with([&] { den::TextureMap(4, torch::tensor({3, 16}, torch::kInt64), v, 0); }, {"[0, 16)"});
  den::test::expect_error_with(
      [&] { den::TextureMap(4, torch::tensor({1, 2}, torch::kInt64), torch::full({2, 1}, NAN, kF64), 0); }, {"finite"});
}

TEST(AtlasFill, UnfittedTexelsTakeTheNearestFittedTexelOnTheirSideOfTheSurface) {
  // Three texels of a thin shell: a fitted one on the front (n = +z) at x = 0, a fitted one on the back (n = -z)
  // at x = 0.05, and an unfitted front texel at x = 0.04: nearer the back one, but it must take the front's.
  den::TextureAtlas atlas;
  atlas.size = 4;
  atlas.texel = torch::tensor({0, 1, 2}, torch::kInt64);
  atlas.position = torch::tensor({{0.0f, 0.0f, 0.0f}, {0.04f, 0.0f, 0.0f}, {0.05f, 0.0f, -0.001f}});
  atlas.normal = torch::tensor({{0.0f, 0.0f, 1.0f}, {0.0f, 0.0f, 1.0f}, {0.0f, 0.0f, -1.0f}});
  auto values = torch::tensor({{1.0, 0.0}, {0.0, 1.0}}, kF64);
  auto out = den::fill_from_nearest_texels(atlas, torch::tensor({0, 2}, torch::kInt64), values);
  ASSERT_EQ(out.size(0), 3);
  EXPECT_TRUE(torch::equal(out[0], values[0]));
  EXPECT_TRUE(torch::equal(out[1], values[0]));
  EXPECT_TRUE(torch::equal(out[2], values[1]));
  den::test::expect_error_with([&] { den::fill_from_nearest_texels(atlas, torch::tensor({7}, torch::kInt64), values.slice(0, 0, 1)); },
                               {"not in the atlas"});
}

TEST(AtlasFill, GridSearchIsTheExactNearestTexelOnFlatAndCurvedSurfaces) {
  for (const bool flat : {true, false}) {
    torch::manual_seed(3);
    den::TextureAtlas atlas;
    atlas.size = 64;
    const int64_t n = 3000;
    atlas.texel = std::get<0>(torch::randperm(64 * 64, torch::kInt64).slice(0, 0, n).sort());
    // A plane (all normals +z), or a unit sphere (normals outward).
    auto p = flat ? torch::cat({torch::rand({n, 2}), torch::zeros({n, 1})}, 1) : torch::randn({n, 3});
    if (!flat) p = p / p.norm(2, 1, true);
    atlas.position = p;
    atlas.normal = flat ? torch::tensor({0.0f, 0.0f, 1.0f}).repeat({n, 1}) : p.clone();
    const int64_t k = 400;
    auto values = torch::arange(k, kF64).unsqueeze(1);
    auto out = den::fill_from_nearest_texels(atlas, atlas.texel.slice(0, 0, k), values);
    // Brute force: the nearest of the k given texels on the same side.
    auto d2 = torch::cdist(p.to(torch::kFloat64), p.slice(0, 0, k).to(torch::kFloat64)).square();
    auto same = torch::matmul(atlas.normal, atlas.normal.slice(0, 0, k).t()) > 0;
    auto best = std::get<1>(torch::where(same, d2, torch::full_like(d2, 1e300)).min(1));
    EXPECT_TRUE(torch::equal(out.squeeze(1).to(torch::kInt64), best)) << (flat ? "flat" : "sphere");
  }
}

// A camera at distance 3 on +z looking at the origin (OpenCV axes: x right, y down, z forward).
den::PinholeCamera front_camera(int64_t size) {
  den::PinholeCamera c;
  c.width = c.height = size;
  c.fx = c.fy = 1.2 * static_cast<double>(size);
  c.cx = c.cy = static_cast<double>(size) / 2;
  c.camera_to_world = {1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, 3, 0, 0, 0, 1};
  return c;
}

TEST(MeshRender, WhiteFurnaceSphereRadiatesTheEnvironmentThroughShadowRays) {
  // A white Lambertian sphere under a constant environment of 1 radiates 1 everywhere; every light sample goes
  // through an Embree shadow ray, so a self-occlusion error (a ray starting inside the surface) would darken it.
  const auto mesh = den::test::uv_sphere(48, 96);
  const den::RayScene rays(mesh);
  den::MeshSurface s;
  s.mesh = &mesh;
  s.rays = &rays;
  s.brdf = [](const torch::Tensor&, const torch::Tensor&, const torch::Tensor& wi, const torch::Tensor& wo,
              const torch::Tensor& n) {
    auto up = ((wi * n).sum(1) > 0) & ((wo * n).sum(1) > 0);
    return up.to(torch::kFloat64).unsqueeze(1).expand({-1, 3}) / M_PI;
  };
  const auto map = den::EnvironmentMap::constant({1.0, 1.0, 1.0});
  const auto image = den::render_environment(s, front_camera(48), map, den::RenderOptions().samples_per_pixel(1).spp(256));
  auto inside = image.coverage > 0.99;
  ASSERT_GT(inside.sum().item<int64_t>(), 500);
  auto values = image.radiance.select(2, 0).masked_select(inside).to(torch::kFloat64);
  // Measured: mean 0.9986, per-pixel RMS deviation 0.037 at 256 spp (the 1 / sqrt(spp) noise of a cosine-lobe
  // estimate); the facets' shading normals differ from the face normal by < 2 degrees, which costs < 0.1 %.
  EXPECT_NEAR(values.mean().item<double>(), 1.0, 0.01);
  EXPECT_LT((values - 1.0).square().mean().sqrt().item<double>(), 0.06);
  EXPECT_EQ((image.coverage > 0).sum().item<int64_t>(), (den::pixel_surface(s, front_camera(48)).front).sum().item<int64_t>());
}

TEST(Relight, ColocatedTablesInTheirGeneralFormAgreeOnTheAxis) {
  const auto options = den::BrdfOptions().colocated(true).fresnel(false);
  const int64_t n_s = options.n_s();
  auto ndf = den::tabulate_ndf(n_s, [](const torch::Tensor& t) { return den::ggx_ndf(t, 0.3); });
  auto B = torch::zeros({n_s + 1, 2, 3}, kF64);
  B.select(1, 0).narrow(0, 0, n_s).copy_(ndf.unsqueeze(1).expand({-1, 3}) * 0.5);
  B.select(1, 1).narrow(0, 0, n_s).copy_(ndf.unsqueeze(1).expand({-1, 3}) * 0.1);
  B.select(0, n_s).copy_(torch::tensor({{0.6, 0.1, 0.1}, {0.1, 0.1, 0.6}}, kF64));
  const den::TabulatedSvbrdf colocated(B, 0.04, options);
  bool extrapolated = false;
  const auto general = den::relightable_model(colocated, &extrapolated);
  EXPECT_TRUE(extrapolated);
  EXPECT_FALSE(general.options().colocated());
  auto c = torch::linspace(0.05, 1.0, 20, kF64);
  auto reduced = den::eval_bases(colocated, den::make_observation_terms(c.view({-1, 1, 1}), colocated.options()));
  auto P = torch::stack({c, c, c, torch::ones_like(c)}, 1).view({-1, 1, 4});  // i = o: h = i, i.h = 1
  auto full = den::eval_bases(general, den::make_observation_terms(P, general.options()));
  EXPECT_TRUE(torch::allclose(full, reduced, 1e-10, 1e-12)) << (full - reduced).abs().max().item<double>();
  bool not_extrapolated = true;
  den::relightable_model(general, &not_extrapolated);
  EXPECT_FALSE(not_extrapolated);
}

/// den fit on the built-in capture (a normal map with directional lights), written to dir/fit.
nlohmann::json fit_builtin(const den::test::TempDir& dir) {
  return den::run_fit(den::RunOptions().out(dir.file("fit")).trainer(den::TrainerOptions().epochs(20).seconds(0)).progress(false));
}

TEST(Relight, NormalMapHeldOutLightsGiveBackTheFitsHeldOutPsnr) {
  den::test::TempDir dir;
  const auto fit = fit_builtin(dir);
  const auto j = den::run_relight(den::RelightOptions().model(dir.file("fit")).out(dir.file("relit")).held_out(true));
  EXPECT_EQ(j.at("kind"), "normal_map");
  EXPECT_EQ(j.at("images").size(), fit.at("n_test_images").get<size_t>());
  // The same renderer on observations built as the loader builds them: the acceptance bound is 0.01 dB.
  EXPECT_NEAR(j.at("psnr_db").get<double>(), fit.at("psnr_test_db").get<double>(), 0.01);
  for (const auto& im : j.at("images")) {
    EXPECT_TRUE(im.at("held_out").get<bool>());
    EXPECT_NEAR(im.at("psnr_db").get<double>(), im.at("fit_psnr_db").get<double>(), 0.01) << im.at("name");
    EXPECT_TRUE(fs::exists(dir.file("relit/" + im.at("exr").get<std::string>())));
    EXPECT_TRUE(fs::exists(dir.file("relit/" + im.at("photo_png").get<std::string>())));
  }
  EXPECT_TRUE(fs::exists(dir.file("relit/relight.json")));
}

TEST(Relight, NewLightsAndEnvironmentTurntableWriteEveryImage) {
  den::test::TempDir dir;
  fit_builtin(dir);
  den::test::write_text(dir.file("lights.json"),
                        R"([{"type": "directional", "direction": [0.3, 0.2, 1], "intensity": [1, 1, 1]},
                            {"type": "colocated", "intensity": [0.5, 0.5, 0.5]}])");
  // A map bright towards +x only: turning it must change the picture.
  auto radiance = torch::full({8, 16, 3}, 0.05, torch::kFloat32);
  radiance.slice(1, 3, 5).fill_(4.0);
  den::write_exr(dir.file("map.exr"), radiance, {"R", "G", "B"});
  const auto j = den::run_relight(den::RelightOptions()
                                      .model(dir.file("fit"))
                                      .out(dir.file("relit"))
                                      .light(dir.file("lights.json"))
                                      .envmap(dir.file("map.exr"))
                                      .turntable(4)
                                      .render(den::RenderOptions().spp(16)));
  ASSERT_EQ(j.at("images").size(), 3u);  // two lights and the map
  EXPECT_TRUE(j.at("psnr_db").is_null());  // no photograph of these lights
  for (const auto& im : j.at("images")) EXPECT_TRUE(fs::exists(dir.file("relit/" + im.at("exr").get<std::string>())));
  for (int k = 0; k < 4; ++k)
    EXPECT_TRUE(fs::exists(dir.file("relit/turntable/frame_00" + std::to_string(k) + ".png"))) << k;
  auto a = den::read_exr(dir.file("relit/relit_light000.exr")).rgb("a");
  auto b = den::read_exr(dir.file("relit/relit_light001.exr")).rgb("b");
  EXPECT_GT((a - b).abs().max().item<double>(), 0.01);  // two lights, two pictures
  auto f0 = den::read_png(dir.file("relit/turntable/frame_000.png")).pixels;
  auto f1 = den::read_png(dir.file("relit/turntable/frame_001.png")).pixels;
  EXPECT_GT((f0 - f1).abs().mean().item<double>(), 0.01);
}

TEST(Relight, BadInputIsRefusedBeforeAnythingIsWritten) {
  den::test::TempDir dir;
  fit_builtin(dir);
  const auto out = dir.file("relit");
  auto run = [&](den::RelightOptions o) { den::run_relight(o.out(o.out().empty() ? out : o.out())); };
  den::test::expect_error_with([&] { run(den::RelightOptions().model(dir.file("nowhere")).held_out(true)); },
                               {"nowhere", "does not exist"});
  den::test::expect_error_with([&] { run(den::RelightOptions().model(dir.file("fit"))); }, {"nothing to render"});
  den::test::expect_error_with([&] { run(den::RelightOptions().model(dir.file("fit")).view(9999)); }, {"--view 9999"});
  // A map that is not lat-long.
  den::write_exr(dir.file("square.exr"), torch::ones({8, 8, 3}), {"R", "G", "B"});
  den::test::expect_error_with([&] { run(den::RelightOptions().model(dir.file("fit")).envmap(dir.file("square.exr"))); },
                               {"square.exr"});
  den::test::write_text(dir.file("bad_light.json"), R"({"type": "spot", "intensity": [1, 1, 1]})");
  den::test::expect_error_with([&] { run(den::RelightOptions().model(dir.file("fit")).light(dir.file("bad_light.json"))); },
                               {"bad_light.json", "type"});
  // An output folder that cannot be made (a file is in the way).
  den::test::write_text(dir.file("blocker"), "x");
  den::test::expect_error_with(
      [&] { run(den::RelightOptions().model(dir.file("fit")).held_out(true).out(dir.file("blocker/relit"))); },
      {"blocker", "output folder"});
  // None of the refused runs wrote anything but the output folder check's own (removed) probe.
  EXPECT_TRUE(!fs::exists(out) || fs::is_empty(out));
  // A model folder missing its checkpoint.
  fs::remove(dir.file("fit/checkpoint.pt"));
  den::test::expect_error_with([&] { run(den::RelightOptions().model(dir.file("fit")).held_out(true)); },
                               {"checkpoint.pt"});
  EXPECT_FALSE(fs::exists(dir.file("relit/relight.json")));
}

}  // namespace
