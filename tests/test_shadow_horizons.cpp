// Horizon maps fitted to the training photographs' shadows (den/scene/shadow_horizons.h) and the fit step that
// adopts them only where a validation split says they predict shadows (train/app/shadow_refine.h).
#include <den/scene/shadow_horizons.h>
#include <den/train/app/export.h>
#include <den/train/app/run.h>
#include <den/train/app/shadow_refine.h>

#include "test_support.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

namespace {

namespace fs = std::filesystem;

/// Lights on a grid: 16 azimuths x 6 elevations (15 to 75 degrees above the image plane), unit, camera frame.
torch::Tensor light_grid() {
  std::vector<torch::Tensor> rows;
  for (int a = 0; a < 16; ++a)
    for (int e = 0; e < 6; ++e) {
      const double az = -M_PI + (a + 0.5) * M_PI / 8, el = (15.0 + 12.0 * e) * M_PI / 180;
      rows.push_back(torch::tensor({std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)},
                                   torch::kFloat64));
    }
  return torch::stack(rows);
}

/// Points with a true horizon per sector: half the points have none (every light reaches them), the other half
/// a horizon between 10 and 70 degrees in each of the 8 sectors. V_true [n_p, m] of the lights.
struct Occluded {
  torch::Tensor horizon;  // [n_p, 8] radians
  torch::Tensor lights;   // [m, 3]
  torch::Tensor V;        // [n_p, m]
};

Occluded occluded_points(int64_t n_p) {
  torch::manual_seed(3);
  Occluded o;
  o.lights = light_grid();
  o.horizon = (10.0 + 60.0 * torch::rand({n_p, 8}, torch::kFloat64)) * (M_PI / 180);
  o.horizon.narrow(0, 0, n_p / 2).fill_(-M_PI);
  const auto az = torch::atan2(o.lights.select(1, 1), o.lights.select(1, 0));
  const auto sector = ((az + M_PI) / (2 * M_PI) * 8).floor().to(torch::kInt64).clamp(0, 7);
  const auto el = torch::asin(o.lights.select(1, 2));
  o.V = (el.unsqueeze(0) > o.horizon.index_select(1, sector)).to(torch::kFloat64);
  return o;
}

/// Every 4th light held out, the others fitted.
std::pair<torch::Tensor, torch::Tensor> light_split(int64_t m) {
  std::vector<int64_t> fit, held;
  for (int64_t j = 0; j < m; ++j) (j % 4 == 3 ? held : fit).push_back(j);
  return {torch::tensor(fit), torch::tensor(held)};
}

}  // namespace

TEST(ShadowHorizons, PredictTheShadowsOfHeldOutLights) {
  const int64_t n_p = 400;
  const auto o = occluded_points(n_p);
  const int64_t m = o.lights.size(0);
  // A rendering as if every light reached every point (a Lambertian 0.6 under i.n = the light's z), the photo its
  // shadowed form with noise; the height field saw nothing (V = 1).
  const auto R = (0.6 * o.lights.select(1, 2)).view({1, m, 1}).expand({n_p, m, 3}).contiguous();
  const auto photo = R * o.V.unsqueeze(-1) + 0.005 * torch::randn({n_p, m, 3}, torch::kFloat64);
  const auto mask = torch::ones({n_p, m}, torch::kBool);
  const auto ones = torch::ones({n_p, m}, torch::kFloat64);
  const auto [fit, held] = light_split(m);
  auto cols = [](const torch::Tensor& t, const torch::Tensor& j) { return t.index_select(1, j); };
  const auto h = den::fit_shadow_horizons(cols(photo, fit), cols(R, fit), cols(mask, fit), cols(ones, fit),
                                          o.lights.index_select(0, fit));
  const auto V = h.visibility(o.lights.index_select(0, held), cols(ones, held));
  const auto truth = cols(o.V, held);
  const double agree = (V == truth).to(torch::kFloat64).mean().item<double>();
  EXPECT_GT(agree, 0.95) << "held-out visibility agrees with the true horizons on " << agree;
  // The unoccluded half keeps every light: no horizon there blocks a held-out light.
  EXPECT_EQ(V.narrow(0, 0, n_p / 2).min().item<double>(), 1.0);
  const double sse_before = (cols(photo, held) - cols(R, held)).pow(2).sum().item<double>();
  const double sse_after = (cols(photo, held) - V.unsqueeze(-1) * cols(R, held)).pow(2).sum().item<double>();
  EXPECT_LT(sse_after, 0.2 * sse_before) << "held-out squared error " << sse_before << " -> " << sse_after;
}

TEST(ShadowHorizons, NoiseAndAHeightFieldThatExplainsThePhotosSetNone) {
  const int64_t n_p = 400;
  const auto o = occluded_points(n_p);
  const int64_t m = o.lights.size(0);
  const auto R = (0.6 * o.lights.select(1, 2)).view({1, m, 1}).expand({n_p, m, 3}).contiguous();
  const auto noise = 0.01 * torch::randn({n_p, m, 3}, torch::kFloat64);
  const auto mask = torch::ones({n_p, m}, torch::kBool);
  // No shadow at all, only noise: nothing to explain.
  const auto none = den::fit_shadow_horizons(R + noise, R, mask, torch::ones({n_p, m}, torch::kFloat64), o.lights);
  EXPECT_EQ(none.points_changed(), 0);
  // The shadows the height field already predicts: it stands.
  const auto known = den::fit_shadow_horizons(R * o.V.unsqueeze(-1) + noise, R, mask, o.V, o.lights);
  EXPECT_EQ(known.points_changed(), 0);
}

TEST(ShadowHorizons, BadShapesAreRefusedByName) {
  const auto L = light_grid();
  const int64_t m = L.size(0);
  const auto I = torch::zeros({5, m, 3}, torch::kFloat64);
  const auto M = torch::ones({5, m}, torch::kBool);
  const auto V = torch::ones({5, m}, torch::kFloat64);
  auto message = [](const std::function<void()>& f) {
    try {
      f();
    } catch (const c10::Error& e) {
      return std::string(e.what_without_backtrace());
    }
    return std::string("(no error)");
  };
  EXPECT_NE(message([&] { den::fit_shadow_horizons(I, I.narrow(1, 0, 3), M, V, L); }).find("lit_render"), std::string::npos);
  EXPECT_NE(message([&] { den::fit_shadow_horizons(I, I, M.to(torch::kFloat64), V, L); }).find("mask"), std::string::npos);
  EXPECT_NE(message([&] { den::fit_shadow_horizons(I, I, M, V, L.narrow(0, 0, 3)); }).find("light_dirs"), std::string::npos);
  EXPECT_NE(message([&] {
              den::fit_shadow_horizons(I, I, M, V, L, den::ShadowHorizonOptions().min_gain(1.0));
            }).find("min_gain"), std::string::npos);
}

namespace {

/// The built-in capture with a height field that saw nothing (V = 1) and, when `occluder`, an occluder the
/// normals do not show: the left half of the sphere's points is shadowed from lights on the left (l_x < 0) below
/// 50 degrees of elevation, in the photographs only.
den::Capture builtin_with_occluder(bool occluder, torch::Tensor* truth = nullptr) {
  auto c = den::load_capture("", den::CaptureOptions());
  c.obs.V = torch::ones({c.obs.n_p(), c.obs.m()}, c.obs.I.scalar_type());
  const auto left = (c.normals.select(1, 0) < 0).unsqueeze(1);                      // [n_p, 1]
  const auto L = c.light_dirs;
  const auto low_left = ((L.select(1, 0) < 0) & (L.select(1, 2) < std::sin(50 * M_PI / 180))).unsqueeze(0);
  const auto V = (~(left & low_left)).to(c.obs.I.scalar_type());
  if (truth) *truth = V;
  if (occluder) c.obs.I = c.obs.I * V.unsqueeze(-1);
  return c;
}

}  // namespace

TEST(ShadowRefine, AnOccluderTheNormalsMissIsFoundAndPredictsHeldOutShadows) {
  torch::Tensor truth;
  const auto c = builtin_with_occluder(true, &truth);
  const auto split = den::split_capture(c, 8);
  const auto r = den::refine_shadows(c, split);
  ASSERT_TRUE(r.tried);
  ASSERT_TRUE(r.adopted) << r.report().dump();
  EXPECT_LT(r.validation_sse_horizons, 0.5 * r.validation_sse_geometric) << r.report().dump();
  // On the held-out images (never read by the fit), the adopted V follows the occluder where the light faces the point
  // (i.n > 0.3: grazing shadows are faint, and a horizon is set only where it removes 30 % of a sector's error).
  const auto test = torch::tensor(split.test);
  const auto facing = c.obs.M.index_select(1, test) & (c.obs.P.index_select(1, test).select(2, 0) > 0.3);
  const auto agree = (r.V.index_select(1, test) == truth.index_select(1, test)).masked_select(facing);
  const auto before = (torch::ones_like(truth.index_select(1, test)) == truth.index_select(1, test)).masked_select(facing);
  const double a = agree.to(torch::kFloat64).mean().item<double>(), b = before.to(torch::kFloat64).mean().item<double>();
  const auto Vt = r.V.index_select(1, test), Tt = truth.index_select(1, test);
  const double n = facing.sum().item<double>();
  const double invented = ((Vt < 0.5) & (Tt > 0.5) & facing).sum().item<double>() / n;
  // The built-in capture has 40 lights, so a sector holds about 4 training lights: measured 0.895 against the
  // height field's 0.781, every remaining disagreement a shadow missed, none invented.
  EXPECT_GT(a, b + 0.08) << "held-out V agrees with the occluder on " << a << " (the height field's: " << b << ")";
  EXPECT_LT(invented, 0.01) << "held-out lights wrongly blocked: " << invented;
  EXPECT_LT(b, 0.9) << "the occluder shadows too little of the held-out images to test anything";
}

TEST(ShadowRefine, ADecisionOnAQuarterOfThePointsAdoptsTheSameHorizons) {
  // The decision on every 4th point, then horizons fitted at every point: the same horizons as a decision on
  // all of them, for a third of the decision's work.
  const auto c = builtin_with_occluder(true);
  const auto split = den::split_capture(c, 8);
  const auto all = den::refine_shadows(c, split, den::ShadowRefineOptions().decision_points(0));
  const auto quarter = den::refine_shadows(c, split, den::ShadowRefineOptions().decision_points(c.obs.n_p() / 4));
  ASSERT_TRUE(all.adopted) << all.report().dump();
  ASSERT_TRUE(quarter.adopted) << quarter.report().dump();
  EXPECT_EQ(all.validation_points, c.obs.n_p());
  EXPECT_LE(quarter.validation_points, c.obs.n_p() / 4 + 1);
  EXPECT_GE(quarter.validation_points, c.obs.n_p() / 4);
  EXPECT_LT(quarter.validation_sse_horizons, 0.5 * quarter.validation_sse_geometric) << quarter.report().dump();
  EXPECT_TRUE(torch::equal(all.horizons.set, quarter.horizons.set));
  EXPECT_TRUE(torch::equal(all.horizons.elevation, quarter.horizons.elevation));
  EXPECT_TRUE(torch::equal(all.V, quarter.V));
  // and a convex capture adopts none on the sample either
  const auto convex = builtin_with_occluder(false);
  const auto none = den::refine_shadows(convex, den::split_capture(convex, 8),
                                        den::ShadowRefineOptions().decision_points(convex.obs.n_p() / 4));
  EXPECT_FALSE(none.adopted) << none.report().dump();
}

TEST(ShadowRefine, AConvexCaptureAdoptsNone) {
  const auto c = builtin_with_occluder(false);
  const auto split = den::split_capture(c, 8);
  const auto r = den::refine_shadows(c, split);
  ASSERT_TRUE(r.tried);
  EXPECT_FALSE(r.adopted) << r.report().dump();
  const auto no_height_field = den::load_capture("", den::CaptureOptions());  // V undefined: nothing to refine
  EXPECT_FALSE(den::refine_shadows(no_height_field, den::split_capture(no_height_field, 8)).tried);
}

TEST(ShadowRefineFit, DiligentCatSavesItsHorizonsAndEvalAndExportReadThemBack) {
  const std::string folder =
#ifdef DEN_SHARED_DIR
      std::string(DEN_SHARED_DIR) +
#else
      std::string("../shared") +
#endif
      "/data/diligent/pmsData_crop/catPNG";
  if (!fs::is_directory(folder)) GTEST_SKIP() << "DiLiGenT data not found at " << folder << " (../shared is absent)";
  den::test::TempDir dir;
  const auto out = dir.file("fit");
  auto o = den::RunOptions().data(folder).out(out).method(den::Method::Io).n_c(3).progress(false);
  o.trainer(den::TrainerOptions().epochs(1));
  const auto j = den::run_fit(o);
  ASSERT_TRUE(j.contains("shadow_horizons")) << j.dump();
  EXPECT_TRUE(j["shadow_horizons"]["adopted"].get<bool>()) << j["shadow_horizons"].dump();
  EXPECT_GT(j["shadow_horizons"]["points_changed"].get<int64_t>(), 0);
  EXPECT_LT(j["shadow_horizons"]["validation_sse_ratio"].get<double>(), 0.995);
  const auto e = den::run_eval(out, "");
  EXPECT_NEAR(e["psnr_db"].get<double>(), j["psnr_db"].get<double>(), 1e-9);
  EXPECT_NEAR(e["psnr_test_db"].get<double>(), j["psnr_test_db"].get<double>(), 1e-9);
  // The export carries them in its DEN_svbrdf data: den eval of the .glb scores the same V.
  const auto glb = dir.file("cat.glb");
  den::run_export(den::ExportOptions().model(out).gltf(glb));
  const auto g = den::run_eval(glb, "");
  EXPECT_NEAR(g["psnr_db"].get<double>(), j["psnr_db"].get<double>(), 1e-9);
  EXPECT_NEAR(g["psnr_test_db"].get<double>(), j["psnr_test_db"].get<double>(), 1e-9);
  // Without the file model.json names, den eval says so instead of scoring another V.
  fs::remove(fs::path(out) / "shadow_horizons.pt");
  try {
    den::run_eval(out, "");
    ADD_FAILURE() << "den eval scored a fit whose shadow_horizons.pt is missing";
  } catch (const c10::Error& err) {
    EXPECT_NE(std::string(err.what_without_backtrace()).find("shadow_horizons.pt"), std::string::npos)
        << err.what_without_backtrace();
  }
}
