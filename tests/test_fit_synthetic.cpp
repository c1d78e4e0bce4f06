// den fit on the built-in synthetic capture recovers the known answer (the per-point SVBRDF, which is
// identifiable, unlike the bases themselves: see den::compare_svbrdf).
#include "test_support.h"

#include <den/train/app/run.h>

#include <cmath>
#include <filesystem>
#include <unistd.h>

TEST(FitSynthetic, RecoversTheKnownSvbrdf) {
  at::set_num_threads(2);
  auto j = den::run_fit(den::RunOptions().n_c(3).progress(false).trainer(
      den::TrainerOptions().epochs(120).batch_size(256).seed(0).light_holdout(0)));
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
      den::TrainerOptions().epochs(3).seed(1).light_holdout(0)));
  auto evaluated = den::run_eval(out.string(), "");
  EXPECT_DOUBLE_EQ(fitted.at("psnr_db").get<double>(), evaluated.at("psnr_db").get<double>());
  EXPECT_DOUBLE_EQ(fitted.at("psnr_test_db").get<double>(), evaluated.at("psnr_test_db").get<double>());
  // One entry per image; the training ones' sums give back the training PSNR.
  const auto& per_image = fitted.at("per_image");
  ASSERT_EQ(per_image.size(), fitted.at("n_images").get<size_t>());
  double sse = 0, n = 0;
  int64_t n_test = 0;
  for (const auto& e : per_image) {
    if (e.at("split") == "test") {
      ++n_test;
      continue;
    }
    sse += std::pow(e.at("rmse").get<double>(), 2) * e.at("n_values").get<double>();
    n += e.at("n_values").get<double>();
  }
  EXPECT_EQ(n_test, fitted.at("n_test_images").get<int64_t>());
  // float32 sums over a different grouping: ~1e-7 relative, 1e-6 dB.
  EXPECT_NEAR(-10.0 * std::log10(sse / n), fitted.at("psnr_db").get<double>(), 1e-5);
  for (const char* f : {"metrics.json", "basis.json", "basis.csv", "weights.exr", "model.json", "checkpoint.pt"})
    EXPECT_TRUE(std::filesystem::exists(out / f)) << f;
  std::filesystem::remove_all(out);
}

TEST(FitSynthetic, AllImagesWritesEveryImagesPhotoRenderAndError) {
  at::set_num_threads(2);
  auto count_maps = [](const std::filesystem::path& dir) {
    int64_t n = 0;
    for (const auto& e : std::filesystem::directory_iterator(dir / "images"))
      n += e.path().extension() == ".exr" ? 1 : 0;
    return n;
  };
  den::test::TempDir dir;
  const auto options = den::RunOptions().n_c(3).progress(false).trainer(den::TrainerOptions().epochs(1).seed(1));
  auto few = den::run_fit(den::RunOptions(options).out(dir.file("few")));
  auto all = den::run_fit(den::RunOptions(options).out(dir.file("all")).all_images(true));
  EXPECT_EQ(count_maps(dir.file("few")), 3 * 3);  // three images: photo, render, error
  EXPECT_EQ(count_maps(dir.file("all")), 3 * all.at("n_images").get<int64_t>());
  EXPECT_GT(all.at("n_images").get<int64_t>(), 3);
}

TEST(FitSynthetic, LightHoldoutFitsFromLightsTheEncoderDidNotSee) {
  // Half of each batch's observations hidden from DM and scored: the fit still recovers the capture.
  at::set_num_threads(2);
  auto run = [](int64_t epochs) {
    return den::run_fit(den::RunOptions().n_c(3).progress(false).trainer(
        den::TrainerOptions().epochs(epochs).batch_size(256).seed(0).light_holdout(0.5)));
  };
  auto j = run(120);
  std::printf("  light hold-out 0.5: train %.2f dB, held out %.2f dB, k_d per point %.3f, NDF per point %.3f\n",
              j.at("psnr_db").get<double>(), j.at("psnr_test_db").get<double>(),
              j.at("ground_truth").at("point_kd_rel_err").get<double>(),
              j.at("ground_truth").at("point_ndf_rel_err").get<double>());
  EXPECT_GE(j.at("psnr_test_db").get<double>(), 50.0);
  EXPECT_LE(j.at("ground_truth").at("point_kd_rel_err").get<double>(), 0.10);
  // Repeatable: the same options give the same fit (that the hidden sets follow the trainer's generator is
  // HeldOutLights.TheStepHidesTheSetItsGeneratorDraws).
  EXPECT_EQ(run(2).at("psnr_db").get<double>(), run(2).at("psnr_db").get<double>());
  EXPECT_THROW(den::run_fit(den::RunOptions().n_c(3).progress(false).trainer(
                   den::TrainerOptions().epochs(1).light_holdout(1.0))),
               c10::Error);
}
