// Extremes end to end: den fit on captures at the edges of what it accepts finishes with finite outputs on disk
// or refuses with a reason naming what is wrong; never a crash, a NaN on disk or a "fit" of nothing.
#include "test_support.h"

#include <den/data/geometry.h>
#include <den/io/exr.h>
#include <den/io/mat.h>
#include <den/io/png.h>
#include <den/train/app/run.h>

#include <cmath>

namespace {
namespace fs = std::filesystem;

/// A directional capture of `normals` [n_p, 3] under `lights` [m, 3] (unit, towards the light), orthographic
/// view (0, 0, 1), unit irradiance; I from `radiance(P)` [n_p, m, 4] -> [n_p, m] (grey, copied to 3 channels).
den::Capture directional(const torch::Tensor& normals, const torch::Tensor& lights,
                         const std::function<torch::Tensor(const torch::Tensor&)>& radiance) {
  den::Capture c;
  c.name = "extreme";
  c.source = "test capture";
  const int64_t n_p = normals.size(0), m = lights.size(0);
  auto o = torch::tensor({0.0, 0.0, 1.0}, torch::kFloat64);
  auto P = den::cosines_from_directions(normals.unsqueeze(1), lights.unsqueeze(0), o).contiguous();
  c.obs.P = P.to(torch::kFloat32);
  // 2 % of deterministic multiplicative noise, so that no model fits exactly (a black capture still does).
  auto noise = 1 + 0.02 * (torch::arange(n_p * m, torch::kFloat64).view({n_p, m}) * 12.9898).sin();
  c.obs.I = (radiance(P) * noise).unsqueeze(2).expand({n_p, m, 3}).to(torch::kFloat32).contiguous();
  c.obs.L = torch::ones({n_p, m, 3}, torch::kFloat32);
  c.obs.M = (P.select(2, 0) > den::kMinDmCosine) & (P.select(2, 1) > 0);
  c.normals = normals.to(torch::kFloat32);
  c.light_dirs = lights.to(torch::kFloat32);
  c.brdf = den::BrdfOptions();
  for (int64_t j = 0; j < m; ++j) c.image_names.push_back("light" + std::to_string(j));
  return c;
}

/// Unit normals of a hemisphere seen from above, on an n x n grid (the corners outside it dropped).
torch::Tensor sphere_normals(int64_t n) {
  auto t = torch::linspace(-0.9, 0.9, n, torch::kFloat64);
  auto x = t.view({1, n}).expand({n, n}).reshape(-1), y = t.view({n, 1}).expand({n, n}).reshape(-1);
  auto inside = (x * x + y * y) < 0.81;
  x = x.masked_select(inside), y = y.masked_select(inside);
  return torch::stack({x, y, (1 - x * x - y * y).sqrt()}, 1);
}

/// m unit light directions at `elevation_deg` above the horizon, spread in azimuth.
torch::Tensor ring_lights(int64_t m, double elevation_deg) {
  auto a = torch::arange(m, torch::kFloat64) * (2 * M_PI / static_cast<double>(m));
  const double e = elevation_deg * M_PI / 180;
  return torch::stack({a.cos() * std::cos(e), a.sin() * std::cos(e), torch::full({m}, std::sin(e), torch::kFloat64)}, 1);
}

/// Lights spread over the upper hemisphere (elevations 30 to 80 degrees).
torch::Tensor spread_lights(int64_t m) {
  std::vector<torch::Tensor> rings;
  for (int64_t k = 0; k < m; ++k) rings.push_back(ring_lights(m, 30.0 + 50.0 * static_cast<double>(k % 5) / 4).narrow(0, k, 1));
  return torch::cat(rings);
}

den::RunOptions quick(const fs::path& out, const std::string& method = "den") {
  return den::RunOptions().out(out.string()).method(den::parse_method(method)).n_c(2).progress(false).trainer(
      den::TrainerOptions().epochs(3).seed(1));
}

/// Every number in a JSON document is finite (NaN and Inf would be written as null: a metric that is null
/// where a number belongs is reported as such, with its path).
void expect_finite_json(const nlohmann::json& j, const std::string& where, const std::vector<std::string>& keys) {
  for (const auto& k : keys) {
    ASSERT_TRUE(j.contains(k)) << where << " has no " << k;
    // PSNR is +infinity for an exact fit (JSON writes it as null): allowed only where the RMSE is 0.
    const auto& v = j.at(k);
    const bool infinite = v.is_null() || (v.is_number() && std::isinf(v.get<double>()) && v.get<double>() > 0);
    if (k.rfind("psnr", 0) == 0 && infinite && j.at("rmse") == 0) continue;
    ASSERT_TRUE(j.at(k).is_number()) << where << ": " << k << " is " << j.at(k).dump();
    EXPECT_TRUE(std::isfinite(j.at(k).get<double>())) << where << ": " << k;
  }
}

/// The fit of `capture` finished: the metrics are finite numbers, and so is every EXR it wrote and every
/// number of basis.json.
void expect_finite_fit(const den::Capture& capture, const den::RunOptions& o) {
  nlohmann::json j;
  ASSERT_NO_THROW(j = den::run_fit(o, den::prepare_capture(capture, o)));
  expect_finite_json(j, "metrics", {"rmse", "psnr_db"});
  std::cout << "[ " << o.method() << " ] rmse " << j.value("rmse", -1.0) << ", psnr " << j["psnr_db"].dump()
            << ", held out " << j["psnr_test_db"].dump() << ", init " << j["psnr_init_db"].dump() << ", timings " << j["timings"].dump() << std::endl;
  const fs::path out = o.out();
  for (const auto& e : fs::recursive_directory_iterator(out)) {
    if (e.path().extension() == ".exr") {
      auto image = den::read_exr(e.path().string());
      EXPECT_TRUE(torch::isfinite(image.pixels).all().item<bool>()) << e.path() << " holds NaN or Inf";
    }
    if (e.path().extension() == ".json") {
      std::ifstream in(e.path());
      const auto text = std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
      EXPECT_EQ(text.find("NaN"), std::string::npos) << e.path();
      EXPECT_EQ(text.find("Infinity"), std::string::npos) << e.path();
    }
  }
  const auto metrics = nlohmann::json::parse(std::ifstream(out / "metrics.json"));
  expect_finite_json(metrics, "metrics.json", {"rmse", "psnr_db"});
}

/// The fit of `capture` is refused before anything is written, with a message holding `reason`.
void expect_refused(const den::Capture& capture, const den::RunOptions& o, const std::string& reason) {
  try {
    den::run_fit(o, den::prepare_capture(capture, o));
    FAIL() << "fitted, but should refuse: " << reason;
  } catch (const c10::Error& e) {
    const std::string msg = e.what_without_backtrace();
    EXPECT_NE(msg.find(reason), std::string::npos) << msg;
  }
  EXPECT_FALSE(fs::exists(fs::path(o.out()) / "metrics.json")) << "a refused fit wrote its outputs";
}

const auto lambert = [](const torch::Tensor& P) { return 0.5 * P.select(2, 0).clamp_min(0); };

TEST(ExtremeFit, GrazingOnlyObservationsFinish) {
  den::test::TempDir dir;
  // Flat, every light 0.2 to 2 degrees above the horizon: i.n from 0.0035 to 0.035.
  auto lights = torch::cat({ring_lights(8, 0.2), ring_lights(8, 2.0)});
  auto normals = torch::tensor({0.0, 0.0, 1.0}, torch::kFloat64).expand({64, 3}).contiguous();
  for (const std::string method : {"den", "io", "acls", "dsc"})
    expect_finite_fit(directional(normals, lights, lambert), quick(dir.path / method, method));
}

TEST(ExtremeFit, MirrorLikeMaterialFinishes) {
  den::test::TempDir dir;
  // A lobe of width 1e-4 in h.n: bright in a few observations, black elsewhere.
  auto mirror = [](const torch::Tensor& P) { return ((P.select(2, 2) - 1) / 1e-4).exp() * 50; };
  for (const std::string method : {"den", "io", "acls", "dsc"})
    expect_finite_fit(directional(sphere_normals(12), spread_lights(24), mirror), quick(dir.path / method, method));
}

TEST(ExtremeFit, BlackMaterialFinishes) {
  den::test::TempDir dir;
  auto black = [](const torch::Tensor& P) { return torch::zeros_like(P.select(2, 0)); };
  for (const std::string method : {"den", "io", "acls", "dsc"})
    expect_finite_fit(directional(sphere_normals(10), spread_lights(16), black), quick(dir.path / method, method));
}

TEST(ExtremeFit, OneImageFinishesWithNothingHeldOut) {
  den::test::TempDir dir;
  auto c = directional(sphere_normals(10), spread_lights(1), lambert);
  // One image leaves none to hold out: the fit trains on it and says so (no held-out score, not a made-up one).
  for (const std::string method : {"den", "io", "acls", "dsc"}) {
    const auto o = quick(dir.path / method, method);
    expect_finite_fit(c, o);
    const auto metrics = nlohmann::json::parse(std::ifstream(dir.path / method / "metrics.json"));
    EXPECT_EQ(metrics.at("n_test_images"), 0);
    EXPECT_TRUE(metrics.at("psnr_test_db").is_null());
  }
}

TEST(ExtremeFit, OnePointFinishes) {
  den::test::TempDir dir;
  auto normal = torch::tensor({{0.2, 0.1, 0.0}}, torch::kFloat64);
  normal.select(1, 2).fill_(std::sqrt(1 - 0.05));
  for (const std::string method : {"den", "io", "acls", "dsc"})
    expect_finite_fit(directional(normal, spread_lights(16), lambert), quick(dir.path / method, method));
}

TEST(ExtremeFit, AllObservationsMaskedIsRefused) {
  den::test::TempDir dir;
  auto c = directional(sphere_normals(10), spread_lights(16), lambert);
  c.obs.M.fill_(false);
  expect_refused(c, quick(dir.path / "out"), "no valid observation");
}

TEST(ExtremeFit, ZeroIntensityLightsAreRefused) {
  den::test::TempDir dir;
  auto c = directional(sphere_normals(10), spread_lights(16), lambert);
  c.obs.L.zero_();
  expect_refused(c, quick(dir.path / "out"), "irradiance");
}

TEST(ExtremeFit, MillionImagesOfOnePointFinish) {
  den::test::TempDir dir;
  const int64_t m = 1000000;
  auto normal = torch::tensor({{0.0, 0.0, 1.0}}, torch::kFloat64);
  // Lights on a spiral over the hemisphere.
  auto k = torch::arange(m, torch::kFloat64);
  auto z = 0.05 + 0.95 * (k + 0.5) / static_cast<double>(m);
  auto r = (1 - z * z).sqrt(), a = k * 2.399963229728653;
  auto lights = torch::stack({r * a.cos(), r * a.sin(), z}, 1);
  expect_finite_fit(directional(normal, lights, lambert), quick(dir.path / "out").trainer(
                                                              den::TrainerOptions().epochs(2).seed(1)));
  // metrics.json lists the worst images only: a million entries would be over 100 MB.
  const auto size = fs::file_size(dir.path / "out" / "metrics.json");
  std::cout << "[ sizes ] metrics.json " << size << " bytes" << std::endl;
  EXPECT_LT(size, 4u << 20);
  const auto metrics = nlohmann::json::parse(std::ifstream(dir.path / "out" / "metrics.json"));
  EXPECT_EQ(metrics.at("n_images"), m);
  EXPECT_EQ(metrics.at("per_image").size(), 4096u);
}

/// A DiLiGenT folder of 8 images of a 6 x 6 hemisphere, every pixel of every image at `value` (8-bit).
fs::path uniform_diligent(const fs::path& dir, double value, double intensity = 1.0) {
  fs::create_directories(dir);
  const int64_t h = 6, w = 6, m = 8;
  auto t = torch::linspace(-0.7, 0.7, w, torch::kFloat64);
  auto x = t.view({1, w}).expand({h, w}), y = -t.view({h, 1}).expand({h, w});
  auto normals = torch::stack({x, y, (1 - x * x - y * y).clamp_min(0).sqrt()}, 2).contiguous();
  den::write_mat_arrays((dir / "Normal_gt.mat").string(), {{"Normal_gt", normals}});
  den::write_png((dir / "mask.png").string(), torch::ones({h, w, 1}));
  std::ofstream names(dir / "filenames.txt"), dirs(dir / "light_directions.txt"),
      intensities(dir / "light_intensities.txt");
  auto lights = spread_lights(m);
  for (int64_t j = 0; j < m; ++j) {
    const std::string name = "img" + std::to_string(j) + ".png";
    den::write_png((dir / name).string(), torch::full({h, w, 3}, value));
    names << name << "\n";
    dirs << lights[j][0].item<double>() << " " << lights[j][1].item<double>() << " " << lights[j][2].item<double>()
         << "\n";
    intensities << intensity << " " << intensity << " " << intensity << "\n";
  }
  return dir;
}

TEST(ExtremeFit, SaturatedEverywhereIsRefusedWithCounts) {
  den::test::TempDir dir;
  const auto folder = uniform_diligent(dir.path / "satPNG", 1.0);
  try {
    den::run_fit(quick(dir.path / "out").data(folder.string()));
    FAIL() << "a capture whose every pixel is saturated was fitted";
  } catch (const c10::Error& e) {
    const std::string msg = e.what_without_backtrace();
    EXPECT_NE(msg.find("no valid observation"), std::string::npos) << msg;
    EXPECT_NE(msg.find("saturated"), std::string::npos) << msg;
    EXPECT_NE(msg.find(folder.string()), std::string::npos) << msg;
  }
  EXPECT_FALSE(fs::exists(dir.path / "out" / "metrics.json"));
}

TEST(ExtremeFit, ZeroIntensityFileIsRefusedNamingIt) {
  den::test::TempDir dir;
  const auto folder = uniform_diligent(dir.path / "darkPNG", 0.3, 0.0);
  try {
    den::run_fit(quick(dir.path / "out").data(folder.string()));
    FAIL() << "lights of zero intensity were accepted";
  } catch (const c10::Error& e) {
    const std::string msg = e.what_without_backtrace();
    EXPECT_NE(msg.find("light_intensities.txt"), std::string::npos) << msg;
  }
}

}  // namespace
