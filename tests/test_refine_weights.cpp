// The closing refinement of a tabulated fit's weights (train/refine_weights.h): each point's exact weights under
// the fit's bases, a ridge towards the fit's own chosen by a validation split of the training images, and
// adopted only where it predicts that split better; and den fit's use of it (saved, read back by den eval).
#include "test_support.h"

#include <den/train/app/capture.h>
#include <den/train/app/run.h>
#include <den/train/refine_weights.h>

#include <filesystem>
#include <fstream>

namespace {

struct Problem {
  den::Capture cap;
  den::PreparedObservations train;
  den::TabulatedSvbrdf model;
  torch::Tensor z_true, uniform;
};

/// The built-in capture (noise-free, rendered from z_true and B_true) under its true bases, optionally with
/// Gaussian noise of `sigma` times the mean pixel added to the photographs.
Problem problem(double sigma = 0.0) {
  at::set_num_threads(2);
  auto cap = den::load_capture("", den::CaptureOptions());
  if (sigma > 0) {
    torch::manual_seed(7);
    auto& I = cap.obs.I;
    I = I + sigma * I.mean() * torch::randn_like(I) * cap.obs.M.unsqueeze(-1);
  }
  const auto B = cap.B_true.to(torch::kFloat64);
  const int64_t n_c = B.size(1);
  return {cap, den::test::prepared(cap.obs, cap.brdf), den::TabulatedSvbrdf(B, cap.f0, cap.brdf, "test: B"),
          cap.z_true.to(torch::kFloat64), torch::full({cap.obs.n_p(), n_c}, 1.0 / n_c, torch::kFloat64)};
}

}  // namespace

TEST(RefineWeights, FindsEachPointsWeightsUnderTheTrueBases) {
  const auto pb = problem();
  const auto r = den::refine_weights(pb.train, pb.model, pb.uniform);
  ASSERT_TRUE(r.adopted);
  // Noise-free photographs: the free least squares (ridge 0) predicts the validation images best, and every
  // smaller ridge predicts them better than the larger one before it.
  EXPECT_EQ(r.ridge, 0.0);
  ASSERT_EQ(r.validation_sse.size(), 3u);
  EXPECT_LT(r.validation_sse[0], r.validation_sse_start);
  for (size_t k = 1; k < r.validation_sse.size(); ++k) EXPECT_LT(r.validation_sse[k], r.validation_sse[k - 1]);
  EXPECT_GT(r.validation_images, 0);
  EXPECT_GT(r.train_mse_start, 1e-6);
  EXPECT_LT(r.train_mse, 1e-12) << "from " << r.train_mse_start;
  // The weights themselves are the truth's (free in scale or not: the truth's sum to 1 and fit exactly), and
  // on the simplex when only it is tried.
  EXPECT_LT((r.z - pb.z_true).abs().max().item<double>(), 1e-4);
  EXPECT_GE(r.z.min().item<double>(), -1e-12);
  const auto on_simplex = den::refine_weights(pb.train, pb.model, pb.uniform, den::RefineWeightsOptions().free_scale(false));
  ASSERT_TRUE(on_simplex.adopted);
  EXPECT_LT((on_simplex.z - pb.z_true).abs().max().item<double>(), 1e-4);
  EXPECT_LT((on_simplex.z.sum(1) - 1).abs().max().item<double>(), 1e-9);
  // The ridge chosen on a sample of the points (every k-th) is the same here, and then solved for every point.
  const auto sampled = den::refine_weights(pb.train, pb.model, pb.uniform, den::RefineWeightsOptions().validation_points(100));
  ASSERT_TRUE(sampled.adopted);
  EXPECT_LT(sampled.validation_points, pb.train.n_p() / 4);
  EXPECT_GE(sampled.validation_points, 100);
  EXPECT_EQ(sampled.ridge, 0.0);
  EXPECT_LT((sampled.z - r.z).abs().max().item<double>(), 1e-12);
}

TEST(RefineWeights, PointsBrighterOrDarkerThanTheBasesTakeWeightsFreeInScale) {
  // Each point's photographs scaled by its own factor in [0.6, 1.4] (an albedo the bases do not span): weights
  // on the simplex cannot follow it, weights free in scale can, and the validation split chooses them.
  auto pb = problem();
  torch::manual_seed(3);
  const auto a = 0.6 + 0.8 * torch::rand({pb.cap.obs.n_p(), 1}, torch::kFloat64);
  pb.cap.obs.I = pb.cap.obs.I * a.unsqueeze(-1).to(pb.cap.obs.I.scalar_type());
  pb.train = den::test::prepared(pb.cap.obs, pb.cap.brdf);
  const auto r = den::refine_weights(pb.train, pb.model, pb.z_true);
  ASSERT_TRUE(r.adopted) << r.report({0.1, 0.01, 0.0}).dump();
  EXPECT_TRUE(r.free_scale);
  EXPECT_EQ(r.ridge, 0.0);
  ASSERT_EQ(r.validation_sse_free_scale.size(), 3u);
  EXPECT_LT(r.validation_sse_free_scale.back(), 1e-3 * r.validation_sse.back());
  EXPECT_LT(r.train_mse, 1e-12) << "from " << r.train_mse_start;
  EXPECT_LT((r.z - a * pb.z_true).abs().max().item<double>(), 1e-4);  // the truth's weights times the scale
  EXPECT_GE(r.z.min().item<double>(), -1e-12);
  // Without the option, only the simplex is tried.
  const auto simplex = den::refine_weights(pb.train, pb.model, pb.z_true, den::RefineWeightsOptions().free_scale(false));
  EXPECT_FALSE(simplex.free_scale);
  EXPECT_TRUE(simplex.validation_sse_free_scale.empty());
  if (simplex.adopted) EXPECT_LT((simplex.z.sum(1) - 1).abs().max().item<double>(), 1e-9);
}

TEST(RefineWeights, ABudgetWithNoTimeForThePassAdoptsNothingAndARoomyOneChangesNothing) {
  // The ridge chosen on a sample, then the pass over every point within options.seconds: with no time left for
  // one chunk nothing changes; with time to spare the weights are those of the unbudgeted pass, bit for bit.
  const auto pb = problem();
  const auto o = den::RefineWeightsOptions().validation_points(100);
  const auto unbudgeted = den::refine_weights(pb.train, pb.model, pb.uniform, o);
  const auto none = den::refine_weights(pb.train, pb.model, pb.uniform, den::RefineWeightsOptions(o).seconds(1e-9));
  const auto roomy = den::refine_weights(pb.train, pb.model, pb.uniform, den::RefineWeightsOptions(o).seconds(1e6));
  ASSERT_TRUE(unbudgeted.adopted);
  EXPECT_EQ(unbudgeted.points_refined, pb.train.n_p());
  EXPECT_FALSE(none.adopted);
  EXPECT_EQ(none.points_refined, 0);
  EXPECT_TRUE(torch::equal(none.z, pb.uniform));
  EXPECT_NE(none.report(o.ridges()).dump().find("no time"), std::string::npos) << none.report(o.ridges()).dump();
  ASSERT_TRUE(roomy.adopted);
  EXPECT_EQ(roomy.points_refined, pb.train.n_p());
  EXPECT_TRUE(torch::equal(roomy.z, unbudgeted.z));
  EXPECT_EQ(roomy.train_mse, unbudgeted.train_mse);
  den::test::expect_error_with(
      [&] { den::refine_weights(pb.train, pb.model, pb.uniform, den::RefineWeightsOptions().seconds(-1.0)); },
      {"seconds", ">= 0"});
}

TEST(RefineWeights, KeepsWeightsThatFreeWeightsWouldOnlyOverFit) {
  // Starting from the truth with noisy photographs, any other weights fit the training images' noise: the free
  // solve lowers no validation error, so nothing is adopted and the weights come back untouched.
  const auto pb = problem(0.05);
  const auto r = den::refine_weights(pb.train, pb.model, pb.z_true);
  EXPECT_FALSE(r.adopted);
  EXPECT_EQ(r.ridge, -1.0);
  EXPECT_TRUE(torch::equal(r.z, pb.z_true));
  EXPECT_GT(r.validation_sse.back(), r.validation_sse_start);
  // From the uniform start under the same noise, the refinement is still adopted: it is the start's error,
  // not the noise, that it removes.
  const auto u = den::refine_weights(pb.train, pb.model, pb.uniform);
  EXPECT_TRUE(u.adopted);
  EXPECT_LT(u.train_mse, 0.5 * u.train_mse_start);
}

TEST(RefineWeights, TooFewImagesAdoptNothing) {
  const auto pb = problem();
  const auto few = pb.train.select_images({0, 1, 2, 3, 4, 5, 6});  // fewer than 2 x validation_every (8)
  const auto r = den::refine_weights(few, pb.model, pb.uniform);
  EXPECT_FALSE(r.adopted);
  EXPECT_TRUE(torch::equal(r.z, pb.uniform));
}

TEST(RefineWeights, BadArgumentsAreRefusedByName) {
  const auto pb = problem();
  den::test::expect_error_with(
      [&] { den::refine_weights(pb.train, pb.model, pb.uniform, den::RefineWeightsOptions().validation_every(1)); },
      {"validation_every", "at least 2"});
  den::test::expect_error_with([&] { den::refine_weights(pb.train, pb.model, pb.uniform.narrow(0, 0, 5)); },
                               {"z0", "[n_p, n_c]"});
  den::test::expect_error_with(
      [&] { den::refine_weights(pb.train, pb.model, pb.uniform, den::RefineWeightsOptions().ridges({0.1, -1.0})); },
      {"ridge", "-1"});
}

TEST(RefineWeightsFit, DenFitSavesRefinedWeightsAndEvalReadsThemBack) {
  at::set_num_threads(2);
  den::test::TempDir dir;
  // A short fit, far from converged, so the exact weights have something to add.
  auto run = [&](bool refine) {
    return den::run_fit(den::RunOptions()
                            .out(dir.file(refine ? "refined" : "encoder"))
                            .refine_weights(refine)
                            .trainer(den::TrainerOptions().epochs(5).seconds(0))
                            .progress(false));
  };
  const auto encoder = run(false), refined = run(true);
  ASSERT_TRUE(refined.at("refine_weights").at("adopted").get<bool>());
  EXPECT_FALSE(encoder.contains("refine_weights"));
  // The same training, then the refinement: it raises the training and the held-out PSNR.
  EXPECT_EQ(refined.at("epochs"), encoder.at("epochs"));
  EXPECT_GT(refined.at("psnr_db").get<double>(), encoder.at("psnr_db").get<double>() + 1.0);
  EXPECT_GT(refined.at("psnr_test_db").get<double>(), encoder.at("psnr_test_db").get<double>());
  // The refined weights are saved (fit.pt) beside the encoder's checkpoint, and den eval reads them back.
  EXPECT_TRUE(std::filesystem::exists(dir.file("refined") + "/fit.pt"));
  EXPECT_FALSE(std::filesystem::exists(dir.file("encoder") + "/fit.pt"));
  const auto e = den::run_eval(dir.file("refined"), "");
  EXPECT_NEAR(e.at("psnr_db").get<double>(), refined.at("psnr_db").get<double>(), 1e-9);
  EXPECT_NEAR(e.at("psnr_test_db").get<double>(), refined.at("psnr_test_db").get<double>(), 1e-9);
  // Without fit.pt, den eval says which file is missing instead of falling back to the encoder's weights.
  std::filesystem::remove(dir.file("refined") + "/fit.pt");
  den::test::expect_error_with([&] { den::run_eval(dir.file("refined"), ""); }, {"fit.pt"});
}
