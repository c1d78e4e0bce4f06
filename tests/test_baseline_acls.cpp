// The ACLS baseline (train/baselines/acls.h) on the built-in synthetic capture.
#include <gtest/gtest.h>

#include "test_support.h"

#include <den/data/synthetic.h>
#include <den/train/baselines/acls.h>

#include <cmath>
#include <iostream>
#include <limits>

namespace {

// The images `index` (int64 [m']) of a capture's observations.
den::Observations images(const den::Observations& obs, const torch::Tensor& index) {
  den::Observations o;
  o.I = obs.I.index_select(1, index);
  o.P = obs.P.index_select(1, index);
  o.L = obs.L.size(1) == obs.m() ? obs.L.index_select(1, index) : obs.L;
  o.M = obs.M.index_select(1, index);
  return o;
}

// Every fourth image is held out (the lights interleave over the cap, so held-out images see the same range of
// angles as the training ones); the rest train.
torch::Tensor held_out_index(int64_t m) { return torch::arange(3, m, 4, torch::kInt64); }
torch::Tensor training_index(int64_t m) {
  auto all = torch::arange(m, torch::kInt64);
  return all.masked_select(all.remainder(4) != 3);
}

double mse_to_psnr(double mse) { return 10.0 * std::log10(1.0 / mse); }  // peak 1: linear pixels in [0, 1]

double psnr(const torch::Tensor& rendered, const den::Observations& obs) {
  auto Mf = obs.M.to(torch::kFloat64).unsqueeze(-1);
  const double n = obs.M.sum().item<double>() * obs.channels();
  auto err = (rendered.to(torch::kFloat64) - obs.I.to(torch::kFloat64)) * Mf;
  return mse_to_psnr(err.pow(2).sum().item<double>() / n);
}

// A small noise-free capture: the 3 default materials on a 20 x 20 normal map (~300 points), 32 lights.
den::Capture capture(den::SyntheticLayout layout) {
  return den::make_synthetic_capture(
      den::SyntheticOptions().resolution(20).m(32).n_c(3).layout(layout).dtype(torch::kFloat64));
}

// The test grid: 16 x 8 (K = 384 per channel at n_c = 3) keeps a table step small.
den::AclsOptions small_grid() { return den::AclsOptions().n_theta_h(16).n_theta_d(8); }

den::BaselineOptions options() { return den::BaselineOptions().n_c(3).seed(1).max_iterations(8); }

struct Fitted {
  den::Capture cap;
  den::Observations train, held;
  std::unique_ptr<den::FittedSvbrdf> fit;
};

// One fit per layout, shared by the tests.
const Fitted& fitted(den::SyntheticLayout layout) {
  static std::map<int, Fitted> cache;
  auto it = cache.find(static_cast<int>(layout));
  if (it != cache.end()) return it->second;
  Fitted f;
  f.cap = capture(layout);
  f.train = images(f.cap.obs, training_index(f.cap.obs.m()));
  f.held = images(f.cap.obs, held_out_index(f.cap.obs.m()));
  f.fit = den::fit_acls(den::test::prepared(f.train), options(), small_grid());
  return cache.emplace(static_cast<int>(layout), std::move(f)).first->second;
}

template <class F>
void expect_error(F&& f, const std::string& needle) {
  try {
    f();
    ADD_FAILURE() << "no error, expected one mentioning " << needle;
  } catch (const c10::Error& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

}  // namespace

TEST(AclsFit, BlendLayoutLowersTheLossAndFitsTheTrainingImages) {
  // Blend: the one-hot k-means start is far from the smooth true weights; the w steps recover them.
  // Measured: start 4.0e-4 (33.9 dB), after 8 iterations 1.5e-6 (58.1 dB).
  const auto& f = fitted(den::SyntheticLayout::Blend);
  ASSERT_EQ(f.fit->trace.size(), static_cast<size_t>(f.fit->iterations + 1));
  const double first = f.fit->trace.front().mse, last = f.fit->trace.back().mse;
  std::cout << "[ ACLS Blend ] start " << first << " (" << mse_to_psnr(first) << " dB), end " << last << " ("
            << mse_to_psnr(last) << " dB), " << f.fit->iterations << " iterations, " << f.fit->trace.back().seconds
            << " s\n";
  EXPECT_GT(first, 1e-4);
  EXPECT_LT(last, 1e-5);
  EXPECT_GT(mse_to_psnr(last), 55.0);
  // Each step is an exact minimisation of the (slightly regularised) loss: the data loss does not rise beyond
  // the regulariser's share.
  for (size_t t = 1; t < f.fit->trace.size(); ++t) {
    EXPECT_LE(f.fit->trace[t].mse, f.fit->trace[t - 1].mse * 1.01) << "iteration " << t;
    EXPECT_GE(f.fit->trace[t].seconds, f.fit->trace[t - 1].seconds);
  }
  // The trace's MSE is the rendered training MSE.
  EXPECT_NEAR(psnr(f.fit->render(den::test::prepared(f.train)), f.train), mse_to_psnr(last), 1e-6);
}

TEST(AclsFit, RegionsLayoutStartsCloseAndImproves) {
  // Regions: the k-means labels are the true one-hot weights, so the first table step alone fits well; the
  // alternation still lowers the loss. Measured: start 1.13e-6 (59.5 dB), end 9.1e-7 (60.4 dB).
  const auto& f = fitted(den::SyntheticLayout::Regions);
  const double first = f.fit->trace.front().mse, last = f.fit->trace.back().mse;
  std::cout << "[ ACLS Regions ] start " << first << " (" << mse_to_psnr(first) << " dB), end " << last << " ("
            << mse_to_psnr(last) << " dB)\n";
  EXPECT_LT(first, 1e-5);
  EXPECT_LT(last, first);
  EXPECT_GT(mse_to_psnr(last), 55.0);
}

TEST(AclsFit, HeldOutImagesAreCloseToTraining) {
  // The bivariate tables generalise to lights between the training ones, less well than they fit them: the
  // (theta_h, theta_d) model cannot express the true BRDF's separate dependence on theta_i and theta_o
  // (shadowing, 1 / (i.n)(o.n)), and the least squares bends the tables to the training lights. Measured:
  // Regions 60.4 dB training, 54.6 dB held-out; Blend 58.1 / 51.9 dB (gap ~6 dB, asserted within 8).
  for (auto layout : {den::SyntheticLayout::Regions, den::SyntheticLayout::Blend}) {
    const auto& f = fitted(layout);
    const double p_train = psnr(f.fit->render(den::test::prepared(f.train)), f.train), p_held = psnr(f.fit->render(den::test::prepared(f.held)), f.held);
    std::cout << "[ ACLS held-out ] training " << p_train << " dB, held-out " << p_held << " dB\n";
    EXPECT_GT(p_held, p_train - 8.0);
    EXPECT_GT(p_held, 48.0);
  }
}

TEST(AclsFit, WeightsTablesAndParameters) {
  const auto& f = fitted(den::SyntheticLayout::Blend);
  EXPECT_EQ(f.fit->method(), "acls");
  EXPECT_EQ(f.fit->n_c(), 3);
  auto w = f.fit->weights();
  ASSERT_EQ(w.sizes(), (std::vector<int64_t>{f.train.n_p(), 3}));
  EXPECT_GE(w.min().item<double>(), 0.0);
  // The w-f scale is fixed by mean_x w_xc = 1 (after the last w step; the table step leaves w alone).
  EXPECT_TRUE(torch::allclose(w.mean(0), torch::ones({3}, torch::kFloat64), 1e-12, 1e-12));
  auto state = f.fit->state();
  ASSERT_EQ(state.at("tables").sizes(), (std::vector<int64_t>{3, 3, 16, 8}));
  EXPECT_GE(state.at("tables").min().item<double>(), 0.0);
  auto j = f.fit->parameters();
  EXPECT_EQ(j["method"], "acls");
  ASSERT_EQ(j["grid"]["theta_h"].size(), 16u);
  ASSERT_EQ(j["grid"]["theta_d"].size(), 8u);
  EXPECT_DOUBLE_EQ(j["grid"]["theta_h"][15].get<double>(), M_PI / 2);
  ASSERT_EQ(j["bases"].size(), 3u);
  EXPECT_EQ(j["bases"][0]["table"].size(), 3u);         // channels
  EXPECT_EQ(j["bases"][0]["table"][0].size(), 16u);     // theta_h
  EXPECT_EQ(j["bases"][0]["table"][0][0].size(), 8u);   // theta_d
  EXPECT_NE(f.fit->stop_reason, "");
}

TEST(AclsState, RoundTripIsIdentical) {
  const auto& f = fitted(den::SyntheticLayout::Blend);
  auto loaded = den::load_acls(f.fit->state());
  EXPECT_TRUE(torch::equal(loaded->weights(), f.fit->weights()));
  EXPECT_TRUE(torch::equal(loaded->state().at("tables"), f.fit->state().at("tables")));
  EXPECT_TRUE(torch::equal(loaded->render(den::test::prepared(f.held)), f.fit->render(den::test::prepared(f.held))));
  EXPECT_EQ(loaded->parameters().dump(), f.fit->parameters().dump());
}

TEST(AclsState, BadStateIsRejectedNamingTheField) {
  const auto& f = fitted(den::SyntheticLayout::Regions);
  auto good = f.fit->state();
  auto with = [&](const std::string& name, const torch::Tensor& t) {
    auto s = good;
    if (t.defined()) s[name] = t; else s.erase(name);
    return s;
  };
  expect_error([&] { den::load_acls(with("weights", {})); }, "'weights'");
  expect_error([&] { den::load_acls(with("tables", {})); }, "'tables'");
  expect_error([&] { den::load_acls(with("tables", good.at("tables").select(3, 0))); }, "[n_c, C, n_theta_h, n_theta_d]");
  expect_error([&] { den::load_acls(with("tables", good.at("tables").narrow(1, 0, 2))); }, "C = 1 or 3");
  expect_error([&] { den::load_acls(with("weights", good.at("weights").narrow(1, 0, 2))); }, "[n_p, 3]");
  expect_error([&] { den::load_acls(with("weights", -good.at("weights"))); }, "'weights' must be >= 0");
  auto nan_tables = good.at("tables").clone();
  nan_tables[0][0][0][0] = std::numeric_limits<double>::quiet_NaN();
  expect_error([&] { den::load_acls(with("tables", nan_tables)); }, "'tables'");
  // A render with another capture's points is refused, naming the shape expected.
  den::Observations few = f.train;
  few.I = few.I.narrow(0, 0, 5);
  few.P = few.P.narrow(0, 0, 5);
  few.L = few.L.dim() == 3 && few.L.size(0) > 1 ? few.L.narrow(0, 0, 5) : few.L;
  few.M = few.M.narrow(0, 0, 5);
  expect_error([&] { f.fit->render(den::test::prepared(few)); }, "[n_p, m, C]");
}

TEST(AclsFit, FiniteAtExtremes) {
  // Cosines exactly at 0 and 1, a point without any valid observation, a black point, float32 input.
  auto cap = capture(den::SyntheticLayout::Regions);
  auto obs = images(cap.obs, torch::arange(0, 12, torch::kInt64));
  obs.P = obs.P.clone();
  obs.I = obs.I.clone();
  obs.M = obs.M.clone();
  obs.P.select(0, 0).fill_(1.0);                         // everything at the normal: theta_h = theta_d = 0
  obs.P.select(0, 1).select(1, 2).fill_(0.0);            // h.n = 0: the last theta_h sample
  obs.P.select(0, 1).select(1, 3).fill_(0.0);            // i.h = 0: the last theta_d sample
  obs.M.select(0, 2).fill_(false);                       // no valid observation
  obs.I.select(0, 2).zero_();
  obs.I.select(0, 3).zero_();                            // black
  auto f32 = obs;
  f32.I = obs.I.to(torch::kFloat32);
  f32.P = obs.P.to(torch::kFloat32);
  f32.L = obs.L.to(torch::kFloat32);
  auto fit = den::fit_acls(den::test::prepared(f32), den::BaselineOptions().n_c(3).max_iterations(2), small_grid());
  auto r = fit->render(den::test::prepared(f32));
  EXPECT_EQ(r.scalar_type(), torch::kFloat32);
  EXPECT_TRUE(torch::isfinite(r).all().item<bool>());
  EXPECT_TRUE(torch::isfinite(fit->weights()).all().item<bool>());
  EXPECT_TRUE(torch::isfinite(fit->state().at("tables")).all().item<bool>());
  EXPECT_EQ(fit->weights()[2].abs().max().item<double>(), 0.0);  // no data: the solver's ridge gives 0
  EXPECT_EQ(r[2].abs().max().item<double>(), 0.0);                // masked: rendered 0
  EXPECT_LT(r[3].abs().max().item<double>(), 1e-6);               // black stays (nearly) black
  for (const auto& t : fit->trace) EXPECT_TRUE(std::isfinite(t.mse));
  EXPECT_EQ(fit->stop_reason, "iterations");
  EXPECT_EQ(fit->iterations, 2);
}

TEST(AclsFit, ColocatedCaptureFitsAlongThetaH) {
  // Co-located: theta_d = 0 throughout, theta_h = theta_i varies; the model is univariate in theta_h.
  // Measured: 38.7 dB at the start, 64.7 dB after 6 iterations.
  auto cap = den::make_synthetic_capture(den::SyntheticOptions()
                                             .rig(den::SyntheticRig::Colocated)
                                             .n_points(200)
                                             .m(24)
                                             .n_c(3)
                                             .layout(den::SyntheticLayout::Blend)
                                             .dtype(torch::kFloat64));
  auto fit = den::fit_acls(den::test::prepared(cap.obs), den::BaselineOptions().n_c(3).max_iterations(6), small_grid());
  const double first = fit->trace.front().mse, last = fit->trace.back().mse;
  std::cout << "[ ACLS co-located ] start " << mse_to_psnr(first) << " dB, end " << mse_to_psnr(last) << " dB\n";
  EXPECT_LT(last, 0.5 * first);
  EXPECT_GT(mse_to_psnr(last), 40.0);
  EXPECT_TRUE(torch::isfinite(fit->render(den::test::prepared(cap.obs))).all().item<bool>());
}

TEST(AclsFit, BadOptionsAreRejected) {
  auto cap = capture(den::SyntheticLayout::Regions);
  expect_error([&] { den::fit_acls(den::test::prepared(cap.obs), den::BaselineOptions().n_c(0)); }, "n_c");
  expect_error([&] { den::fit_acls(den::test::prepared(cap.obs), options(), den::AclsOptions().n_theta_h(1)); }, "n_theta_h");
  expect_error([&] { den::fit_acls(den::test::prepared(cap.obs), options(), den::AclsOptions().smoothness(-1)); }, "smoothness");
}
