// The IO baseline (Nam et al. 2018 alternation on den's tabulated model) on the built-in synthetic capture.
#include <gtest/gtest.h>

#include "test_support.h"

#include <den/brdf/microfacet.h>
#include <den/data/synthetic.h>
#include <den/train/baselines/io.h>
#include <den/train/app/capture.h>
#include <den/train/tabulated_fit.h>

namespace {
double psnr_of(const den::FittedSvbrdf& fit, const den::Observations& obs) {
  auto prep = den::test::prepared(obs);
  auto r = fit.render(prep).to(torch::kFloat64);
  const double mse = (r - prep.target.to(torch::kFloat64)).pow(2).sum().item<double>() / prep.n_values();
  return -10 * std::log10(mse);
}
}  // namespace

TEST(IoBaseline, LowersTheLossMonotonicallyAndFitsTheCapture) {
  at::set_num_threads(2);
  auto cap = den::load_capture("", den::CaptureOptions());
  auto train = den::select_images(cap.obs, den::other_images(cap.obs.m(), den::held_out_images(cap.obs.m(), 8)));
  auto test = den::select_images(cap.obs, den::held_out_images(cap.obs.m(), 8));
  auto fit = den::fit_io(den::test::prepared(train, cap.brdf), den::BaselineOptions().n_c(3).max_iterations(8).f0(cap.f0));
  ASSERT_GE(fit->trace.size(), 3u);
  const double start = fit->trace.front().mse, end = fit->trace.back().mse;
  // Measured (8 alternations): 1.17e-3 at the k-means start to 5.3e-5 (42.8 dB train, 41.0 dB held out; DEN
  // reaches 59 dB here: IO settles in a poorer optimum from the same start). The z step is exact and the table
  // step is line-searched, so the loss never rises.
  EXPECT_LT(end, 0.1 * start);
  for (size_t k = 1; k < fit->trace.size(); ++k)
    EXPECT_LE(fit->trace[k].mse, fit->trace[k - 1].mse * (1 + 1e-9)) << "half-step " << k;
  EXPECT_GE(psnr_of(*fit, train), 40.0);
  EXPECT_GE(psnr_of(*fit, test), 38.0);
  // Weights stay on the simplex.
  auto z = fit->weights();
  EXPECT_GE(z.min().item<double>(), -1e-12);
  EXPECT_LT((z.sum(1) - 1).abs().max().item<double>(), 1e-9);
  EXPECT_EQ(fit->method(), "io");
}

TEST(IoBaseline, FromTheTruthStaysThereAndFromPerturbedTablesReturns) {
  // The alternation's fixed point is the truth: the z step and the table step (S held) are exact there.
  at::set_num_threads(2);
  auto cap = den::load_capture("", den::CaptureOptions());
  auto B = cap.B_true.to(torch::kFloat64), z = cap.z_true.to(torch::kFloat64);
  auto opts = den::BaselineOptions().max_iterations(2).f0(cap.f0);
  const auto train = den::test::prepared(cap.obs, cap.brdf);
  auto fit = den::fit_io_from(train, B, z, opts, den::IoOptions().smoothness(0));
  // Measured: 7.5e-16 at the start, 2.1e-16 after two alternations (float32 pixels rendered in float64).
  EXPECT_LT(fit->trace.back().mse, 1e-14);
  // Tables 30 % too high and albedos 20 % too low: three alternations bring the loss down 1000-fold
  // (measured 3.9e-4 to 3.2e-7).
  auto B2 = B.clone();
  B2.narrow(0, 0, cap.brdf.n_s()).mul_(1.3);
  B2[cap.brdf.n_s()].mul_(0.8);
  fit = den::fit_io_from(train, B2, z, opts.max_iterations(3), den::IoOptions().smoothness(0));
  EXPECT_LT(fit->trace.back().mse, 1e-3 * fit->trace.front().mse);
}

TEST(IoBaseline, WithoutTableStepsSolvesEachPointsZUnderTheTablesGiven) {
  // update_tables(false): one exact z step under the true tables from uniform weights, the tables untouched.
  at::set_num_threads(2);
  auto cap = den::load_capture("", den::CaptureOptions());
  const auto B = cap.B_true.to(torch::kFloat64);
  const auto z0 = torch::full({cap.obs.n_p(), B.size(1)}, 1.0 / B.size(1), torch::kFloat64);
  const auto train = den::test::prepared(cap.obs, cap.brdf);
  const auto fit = den::fit_io_from(train, B, z0, den::BaselineOptions().max_iterations(5).f0(cap.f0),
                                    den::IoOptions().update_tables(false));
  EXPECT_EQ(fit->iterations, 1);
  EXPECT_TRUE(torch::equal(fit->state().at("B"), B));
  // The truth's z is the optimum under the true tables, so one exact step reaches it (float32 pixels, float64
  // solve); the uniform start is far from it.
  EXPECT_LT(fit->trace.back().mse, 1e-12) << "from " << fit->trace.front().mse;
  EXPECT_GT(fit->trace.front().mse, 1e-6);
  EXPECT_THROW(den::fit_io_from(train, B, z0, den::BaselineOptions(), den::IoOptions().update_z(false).update_tables(false)),
               c10::Error);
}

TEST(IoBaseline, StateRoundTripRendersIdentically) {
  at::set_num_threads(2);
  auto cap = den::load_capture("", den::CaptureOptions());
  auto fit = den::fit_io(den::test::prepared(cap.obs, cap.brdf), den::BaselineOptions().n_c(2).max_iterations(1).f0(cap.f0));
  auto again = den::load_tabulated_fit("io", fit->state());
  EXPECT_TRUE(torch::equal(fit->render(den::test::prepared(cap.obs)), again->render(den::test::prepared(cap.obs))));
  auto state = fit->state();
  state.erase("z");
  EXPECT_THROW(
      {
        try {
          den::load_tabulated_fit("io", state);
        } catch (const c10::Error& e) {
          EXPECT_NE(std::string(e.what()).find("'z'"), std::string::npos) << e.what();
          throw;
        }
      },
      c10::Error);
  state = fit->state();
  state["B"] = torch::zeros({5, 2, 3}, torch::kFloat64);
  EXPECT_THROW(den::load_tabulated_fit("io", state), c10::Error);
}

TEST(CapturePerturbNormals, ZeroNoiseKeepsTheGeometryAndNoiseStaysWithinItsAmplitude) {
  auto cap = den::load_capture("", den::CaptureOptions());
  auto same = den::perturb_normals(cap, 0.0, 1);
  EXPECT_LT((same.obs.P - cap.obs.P).abs().max().item<double>(), 1e-5);
  auto noisy = den::perturb_normals(cap, 6.0, 1);
  auto cos_angle = (noisy.normals.to(torch::kFloat64) * cap.normals.to(torch::kFloat64)).sum(1).clamp(-1, 1);
  auto angle_deg = torch::acos(cos_angle) * (180.0 / M_PI);
  // Only the polar angle moves, by at most the amplitude; uniform noise in [-6, 6] has mean |delta| 3 degrees
  // (less near the pole and the rim, where the clamp bites).
  EXPECT_LE(angle_deg.max().item<double>(), 6.0 + 1e-3);
  EXPECT_NEAR(angle_deg.mean().item<double>(), 3.0, 0.4);
  EXPECT_TRUE(torch::equal(den::perturb_normals(cap, 6.0, 1).obs.P, noisy.obs.P));  // seeded
  EXPECT_FALSE(torch::equal(den::perturb_normals(cap, 6.0, 2).obs.P, noisy.obs.P));
  auto colocated = den::load_capture("builtin:colocated", den::CaptureOptions());
  EXPECT_THROW(den::perturb_normals(colocated, 1.0, 0), c10::Error);
}

TEST(CaptureExpandColocated, GeneralModelRendersTheSameAsTheSimplification) {
  // With Fresnel off (the co-located model has no i.h-dependent term), the general model on the expanded
  // cosines evaluates the same reflectance as the co-located model.
  auto cap = den::load_capture("builtin:colocated", den::CaptureOptions().brdf(den::BrdfOptions().fresnel(false)));
  ASSERT_TRUE(cap.brdf.colocated());
  ASSERT_EQ(cap.obs.P.size(2), 1);
  auto general = den::expand_colocated(cap);
  ASSERT_FALSE(general.brdf.colocated());
  ASSERT_EQ(general.obs.P.size(2), 4);
  auto B = cap.B_true.to(torch::kFloat64);
  auto a = den::eval_bases(den::TabulatedSvbrdf(B, cap.f0, cap.brdf),
                           den::make_observation_terms(cap.obs.P.to(torch::kFloat64), cap.brdf));
  auto b = den::eval_bases(den::TabulatedSvbrdf(B, cap.f0, general.brdf),
                           den::make_observation_terms(general.obs.P.to(torch::kFloat64), general.brdf));
  EXPECT_LT(((a - b).abs() / (a.abs() + 1e-12)).max().item<double>(), 1e-9);
}
