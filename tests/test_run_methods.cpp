// den fit --method io|dsc|acls and --nc auto through run_fit: the same metrics and outputs as DEN, and den eval
// reproduces a baseline's metrics from its saved parameters.
#include <gtest/gtest.h>

#include <den/train/app/nc_select.h>
#include <den/train/app/run.h>

#include "test_support.h"

#include <filesystem>
#include <iostream>

namespace {
struct MethodCase {
  std::string method;
  int64_t iterations;
  double min_psnr_db;  // measured on the built-in capture, with a margin (see the values below)
};
void PrintTo(const MethodCase& c, std::ostream* os) { *os << c.method << " (" << c.iterations << " iterations)"; }

class RunMethod : public ::testing::TestWithParam<MethodCase> {};

TEST_P(RunMethod, WritesTheOutputsAndEvalReproducesTheMetrics) {
  at::set_num_threads(2);
  den::test::TempDir dir("den_method");
  const auto& p = GetParam();
  auto fitted = den::run_fit(den::RunOptions().method(den::parse_method(p.method)).out(dir.path.string()).progress(false).trainer(
      den::TrainerOptions().epochs(p.iterations).seconds(30).seed(0)));
  EXPECT_EQ(fitted.at("method"), p.method);
  EXPECT_GE(fitted.at("psnr_db").get<double>(), p.min_psnr_db);
  EXPECT_TRUE(std::isfinite(fitted.at("psnr_test_db").get<double>()));
  for (const char* key : {"rmse", "rmse_test", "epochs", "seconds", "n_c", "n_points", "n_images", "psnr_init_db"})
    EXPECT_TRUE(fitted.contains(key)) << key;
  for (const char* f : {"metrics.json", "basis.json", "weights.exr", "model.json", "fit.pt", "trace.csv"})
    EXPECT_TRUE(std::filesystem::exists(dir.path / f)) << f;
  auto evaluated = den::run_eval(dir.path.string(), "");
  EXPECT_NEAR(fitted.at("psnr_db").get<double>(), evaluated.at("psnr_db").get<double>(), 1e-9);
  EXPECT_NEAR(fitted.at("psnr_test_db").get<double>(), evaluated.at("psnr_test_db").get<double>(), 1e-9);
}

// Floors: the training PSNR measured on the built-in capture (io 43.2 dB in 10 alternations; dsc 29.2 dB, its
// Beckmann lobe cannot match the capture's GGX material; acls 33.7 dB in 3 iterations), minus a margin.
INSTANTIATE_TEST_SUITE_P(Baselines, RunMethod,
                         ::testing::Values(MethodCase{"io", 10, 40.0}, MethodCase{"dsc", 10, 26.0},
                                           MethodCase{"acls", 3, 30.0}),
                         [](const ::testing::TestParamInfo<MethodCase>& info) { return info.param.method; });

TEST(RunMethodErrors, UnknownMethodIsRefusedByNameListingTheMethods) {
  try {
    den::parse_method("lmpca", "den fit");
    FAIL() << "expected an error";
  } catch (const c10::Error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("'lmpca'"), std::string::npos) << what;
    for (const auto& m : den::methods()) EXPECT_NE(what.find(m.name), std::string::npos) << what;
  }
}

TEST(RunMethodErrors, RdenIsDenFromARandomStart) {
  EXPECT_EQ(den::resolve_start(den::Method::Rden, den::InitMethod::KMeans),
            std::make_pair(den::Method::Rden, den::InitMethod::Random));
  EXPECT_EQ(den::resolve_start(den::Method::Den, den::InitMethod::Random),
            std::make_pair(den::Method::Rden, den::InitMethod::Random));
  EXPECT_EQ(den::resolve_start(den::Method::Den, den::InitMethod::KMeans),
            std::make_pair(den::Method::Den, den::InitMethod::KMeans));
  for (const auto& m : den::methods()) EXPECT_EQ(den::parse_method(m.name), m.method) << m.name;
}

TEST(NcSweep, PicksTheSmallestNcWithinTheToleranceOfTheBestHeldOutError) {
  at::set_num_threads(2);
  den::test::TempDir dir("den_ncsweep");
  auto r = den::sweep_nc(den::RunOptions().out(dir.path.string()).progress(false).trainer(
                             den::TrainerOptions().epochs(60).batch_size(256).seed(0).light_holdout(0)),
                         den::NcSweepOptions().candidates({1, 2, 3, 4}).tolerance(0.01));
  ASSERT_EQ(r.rows.size(), 4u);
  double best = 1e9;
  for (const auto& row : r.rows) best = std::min(best, row.rmse_test);
  for (const auto& row : r.rows) {
    std::cout << "n_c " << row.n_c << ": held-out RMSE " << row.rmse_test << "\n";
    if (row.n_c < r.chosen) EXPECT_GT(row.rmse_test, 1.01 * best) << "n_c " << row.n_c;
    if (row.n_c == r.chosen) EXPECT_LE(row.rmse_test, 1.01 * best);
  }
  // The capture has three materials of distinct colours: fewer bases cannot blend them, so n_c 1 and 2 are far
  // off the best and never chosen (a fourth basis may still help a short fit: more bases, faster descent).
  EXPECT_GE(r.chosen, 3);
  EXPECT_GT(r.rows[1].rmse_test, 1.5 * best);
  EXPECT_TRUE(std::filesystem::exists(dir.path / "nc_sweep.csv"));
  EXPECT_TRUE(std::filesystem::exists(dir.path / "metrics.json"));
  EXPECT_EQ(r.chosen_metrics.at("n_c").get<int64_t>(), r.chosen);
}

TEST(RunOptionsJson, ReadsBackWhatItWrites) {
  const auto o = den::RunOptions()
                     .data("some/folder")
                     .method(den::Method::Acls)
                     .n_c(4)
                     .init(den::InitMethod::Random)
                     .io_start(3)
                     .dtype(torch::kFloat64)
                     .brdf(den::BrdfOptions().n_s(45).fresnel(false))
                     .trainer(den::TrainerOptions().epochs(7).seed(9).lr(0.5));
  const nlohmann::json j = o;
  EXPECT_EQ(j.at("method"), "acls");
  EXPECT_EQ(j.at("init"), "random");
  EXPECT_EQ(j.at("dtype"), "float64");
  EXPECT_EQ(nlohmann::json(den::RunOptions()).at("io_start"), "auto");
  const auto back = j.get<den::RunOptions>();
  EXPECT_EQ(nlohmann::json(back), j);
  // Keys absent: the struct's defaults.
  const auto defaults = nlohmann::json::object().get<den::RunOptions>();
  EXPECT_EQ(nlohmann::json(defaults), nlohmann::json(den::RunOptions()));
  EXPECT_THROW(nlohmann::json({{"method", "lmpca"}}).get<den::RunOptions>(), c10::Error);
  EXPECT_THROW(nlohmann::json({{"dtype", "half"}}).get<den::RunOptions>(), c10::Error);
}

}  // namespace
