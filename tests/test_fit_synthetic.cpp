// den fit on the built-in synthetic capture recovers the known answer (the per-point SVBRDF, which is
// identifiable, unlike the bases themselves: see den::compare_svbrdf).
#include <gtest/gtest.h>

#include <train/run.h>

#include <filesystem>
#include <unistd.h>

TEST(FitSynthetic, RecoversTheKnownSvbrdf) {
  at::set_num_threads(2);
  auto j = den::run_fit(den::RunOptions().n_c(3).progress(false).trainer(
      den::TrainerOptions().epochs(120).batch_size(256).seed(0)));
  const auto& gt = j.at("ground_truth");
  // Measured (seed 0, 120 epochs): train 65.6 dB, held out 63.0 dB, k_d per point 3.7 %, NDF per point 23 %
  // (theta_h <= 20 degrees, dominated by the few samples near theta_h = 0 that only mirror-like observations
  // reach). The bounds leave a margin for other thread counts and BLAS builds.
  EXPECT_GE(j.at("psnr_db").get<double>(), 60.0);
  EXPECT_GE(j.at("psnr_test_db").get<double>(), 58.0);
  EXPECT_LE(gt.at("point_kd_rel_err").get<double>(), 0.06);
  EXPECT_LE(gt.at("point_ndf_rel_err").get<double>(), 0.30);
  // A convex sphere casts no shadows: no observation should look like one once the fit is good.
  EXPECT_EQ(j.at("error_breakdown").at("shadow_like_fraction").get<double>(), 0.0);
}

TEST(FitSynthetic, EvalRecomputesTheFitMetrics) {
  at::set_num_threads(2);
  const auto out = std::filesystem::temp_directory_path() / ("den_eval_" + std::to_string(::getpid()));
  auto fitted = den::run_fit(den::RunOptions().n_c(3).out(out.string()).progress(false).trainer(
      den::TrainerOptions().epochs(3).seed(1)));
  auto evaluated = den::run_eval(out.string(), "");
  EXPECT_DOUBLE_EQ(fitted.at("psnr_db").get<double>(), evaluated.at("psnr_db").get<double>());
  EXPECT_DOUBLE_EQ(fitted.at("psnr_test_db").get<double>(), evaluated.at("psnr_test_db").get<double>());
  for (const char* f : {"metrics.json", "basis.json", "basis.csv", "weights.exr", "model.json", "checkpoint.pt"})
    EXPECT_TRUE(std::filesystem::exists(out / f)) << f;
  std::filesystem::remove_all(out);
}
