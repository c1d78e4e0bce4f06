// DSC baseline (docs/design.md 7): per-cluster Cook-Torrance fits recover the synthetic capture's Beckmann materials.
#include <gtest/gtest.h>

#include "test_support.h"

#include <den/data/synthetic.h>
#include <den/train/baselines/dsc.h>
#include <den/util/tensor_options.h>

#include <chrono>
#include <cmath>

namespace {

using den::kF64;
using Mat = den::SynthMaterial;
using Ndf = den::AnalyticLobe::Ndf;

// Three Beckmann materials on the Regions layout (pie slices), distinct albedos so the diffuse k-means separates
// them; k_s chosen so the highlights peak near 0.5-0.9 with F0 = 0.04.
std::vector<Mat> beckmann_materials(double f0 = 0.04) {
  return {den::synthetic_material(Ndf::Beckmann, 0.15, 5.0, {{0.40, 0.06, 0.05}}, f0),
          den::synthetic_material(Ndf::Beckmann, 0.30, 8.0, {{0.12, 0.50, 0.14}}, f0),
          den::synthetic_material(Ndf::Beckmann, 0.50, 12.0, {{0.50, 0.58, 0.80}}, f0)};
}

// Built once and shared by the tests.
const den::Capture& beckmann_capture() {
  static const den::Capture cap = den::make_synthetic_capture(den::SyntheticOptions()
                                         .n_c(3)
                                         .materials(beckmann_materials())
                                         .layout(den::SyntheticLayout::Regions)
                                         .resolution(40)
                                         .m(40)
                                         .dtype(torch::kFloat64));
  return cap;
}

double render_psnr(const torch::Tensor& render, const den::Observations& obs) {
  auto M = obs.M.to(torch::kFloat64).unsqueeze(-1);
  auto sse = ((render.to(torch::kFloat64) - obs.I.to(torch::kFloat64)) * M).pow(2).sum().item<double>();
  auto mse = sse / (obs.M.sum().item<double>() * static_cast<double>(obs.channels()));
  return -10.0 * std::log10(mse);
}

}  // namespace

TEST(DscFit, RecoversBeckmannRoughnessPerCluster) {
  auto cap = beckmann_capture();
  const auto t0 = std::chrono::steady_clock::now();
  auto fit = den::fit_dsc(den::test::prepared(cap.obs), den::BaselineOptions().n_c(3).seed(0).f0(0.04));
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(fit->method(), "dsc");
  EXPECT_EQ(fit->n_c(), 3);
  EXPECT_EQ(fit->stop_reason, "converged");
  ASSERT_GE(fit->trace.size(), 2u);
  EXPECT_GE(fit->iterations, 1);
  // The fit lowers the diffuse-only start's error by orders of magnitude.
  EXPECT_LT(fit->trace.back().mse, 1e-3 * fit->trace.front().mse);

  auto state = fit->state();
  auto labels = state.at("labels");
  auto truth = cap.z_true.argmax(1);
  auto w = fit->weights();
  EXPECT_EQ(w.sizes(), (std::vector<int64_t>{cap.obs.n_p(), 3}));
  EXPECT_TRUE(torch::allclose(w.sum(1), torch::ones({cap.obs.n_p()}, kF64)));
  auto mats = beckmann_materials();
  std::vector<int64_t> used;
  for (int64_t c = 0; c < 3; ++c) {
    auto members = labels.masked_select(truth == c);
    ASSERT_GT(members.numel(), 0);
    const int64_t k = std::get<0>(torch::mode(members)).item<int64_t>();  // majority cluster of material c
    EXPECT_EQ(std::count(used.begin(), used.end(), k), 0) << "two materials share cluster " << k;
    used.push_back(k);
    // Noise-free Regions capture: the diffuse clusters are the materials exactly.
    EXPECT_EQ((members == k).sum().item<int64_t>(), members.numel());
    const double alpha = state.at("alpha")[k].item<double>();
    const double rel = std::abs(alpha / mats[c].lobe().alpha - 1.0);
    const auto kd_true = torch::tensor({mats[c].lobe().k_d[0], mats[c].lobe().k_d[1], mats[c].lobe().k_d[2]}, kF64);
    const double kd_err = (state.at("kd")[k] - kd_true).abs().max().item<double>();
    // Lights within 55 degrees of the view: (1 - i.h)^5 < 3e-3, so F varies by < 8 % over the capture and the
    // data pin down k_s F0 (the specular scale) far better than k_s and F0 apart.
    const double f0 = state.at("f0")[k].item<double>();
    const double ks_rel = (state.at("ks")[k] * f0 / (mats[c].lobe().k_s[0] * 0.04) - 1.0).abs().max().item<double>();
    std::printf("  material %lld: alpha %.4f (true %.2f, rel err %.2e), k_d err %.2e, F0 %.4f (true 0.04), "
                "k_s F0 rel err %.2e\n",
                static_cast<long long>(c), alpha, mats[c].lobe().alpha, rel, kd_err, f0, ks_rel);
    // Measured (seed 0): alpha rel err 7.5e-4 / 2.7e-4 / 3.6e-6, k_d err <= 2.3e-4, k_s rel err <= 6.8e-4 (the
    // capture's table interpolant and Ashikhmin quadrature differ from the analytic lobe and Smith G1 by about
    // that much). The required bound is 10 % on alpha; these are 5-10 times the measured errors.
    EXPECT_LT(rel, 0.10);
    EXPECT_LT(rel, 5e-3);
    EXPECT_LT(kd_err, 2e-3);
    EXPECT_LT(ks_rel, 5e-3);
  }
  auto j = fit->parameters();
  EXPECT_EQ(j.at("clusters").size(), 3u);
  EXPECT_EQ(j.at("clusters")[0].at("k_d").size(), 3u);
  std::printf("  fit seconds %.3f, iterations %lld\n", seconds, static_cast<long long>(fit->iterations));
}

TEST(DscFit, RenderReproducesTheCapture) {
  auto cap = beckmann_capture();
  auto fit = den::fit_dsc(den::test::prepared(cap.obs), den::BaselineOptions().n_c(3).seed(0));
  auto I = fit->render(den::test::prepared(cap.obs));
  ASSERT_EQ(I.sizes(), cap.obs.I.sizes());
  EXPECT_EQ(I.scalar_type(), torch::kFloat64);
  EXPECT_TRUE(torch::isfinite(I).all().item<bool>());
  EXPECT_TRUE((I.masked_select(~cap.obs.M.unsqueeze(-1).expand_as(I)) == 0).all().item<bool>());
  const double db = render_psnr(I, cap.obs);
  // The trace's last MSE is the training MSE of this render.
  EXPECT_NEAR(-10.0 * std::log10(fit->trace.back().mse), db, 1e-6);
  std::printf("  training PSNR %.2f dB\n", db);
  // Measured 88.9 dB: the residual is the capture's tabulated-lobe and table-shadowing error, not the fit.
  EXPECT_GT(db, 80.0);

  // Relighting: a capture with other lights (same points) is rendered as well as the training one.
  auto other = den::make_synthetic_capture(den::SyntheticOptions()
                                               .n_c(3)
                                               .materials(beckmann_materials())
                                               .resolution(40)
                                               .m(17)
                                               .max_light_angle(70.0)
                                               .dtype(torch::kFloat64));
  const double db_test = render_psnr(fit->render(den::test::prepared(other.obs)), other.obs);
  std::printf("  relit PSNR %.2f dB\n", db_test);
  // Measured 87.1 dB (lights out to 70 degrees, trained within 55: the weakly identified F0 extrapolates).
  EXPECT_GT(db_test, 80.0);
}

TEST(DscFit, NoisyQuantisedCaptureStaysClose) {
  // Pixel noise sigma 0.01 and 8-bit quantisation (clipped to [0, 1], so the shiny highlights saturate).
  auto cap = den::make_synthetic_capture(den::SyntheticOptions()
                                             .n_c(3)
                                             .materials(beckmann_materials())
                                             .resolution(40)
                                             .m(40)
                                             .noise_sigma(0.01)
                                             .bits(8)
                                             .seed(5));
  auto fit = den::fit_dsc(den::test::prepared(cap.obs), den::BaselineOptions().n_c(3).seed(0));
  EXPECT_EQ(cap.obs.I.scalar_type(), torch::kFloat32);
  EXPECT_EQ(fit->render(den::test::prepared(cap.obs)).scalar_type(), torch::kFloat32);
  auto labels = fit->state().at("labels");
  auto truth = cap.z_true.argmax(1);
  auto mats = beckmann_materials();
  for (int64_t c = 0; c < 3; ++c) {
    const int64_t k = std::get<0>(torch::mode(labels.masked_select(truth == c))).item<int64_t>();
    const double rel = std::abs(fit->state().at("alpha")[k].item<double>() / mats[c].lobe().alpha - 1.0);
    std::printf("  noisy material %lld: alpha rel err %.2e\n", static_cast<long long>(c), rel);
    EXPECT_LT(rel, 0.10);
    EXPECT_LT(rel, 0.01);  // measured <= 1.7e-3
  }
  // Lights within 55 degrees and noise sigma 0.01: F moves by < 8 %, far inside the noise, so fitting F0 gains
  // less than fitting noise would and the start (0.04, the truth) is held.
  std::printf("  noisy F0 %s\n", torch::str(fit->state().at("f0")).c_str());
  EXPECT_TRUE(torch::equal(fit->state().at("f0"), torch::full({3}, 0.04, kF64)));
  const double db = render_psnr(fit->render(den::test::prepared(cap.obs)).to(torch::kFloat64), cap.obs);
  std::printf("  noisy training PSNR %.2f dB (noise floor %.2f dB)\n", db, -20.0 * std::log10(0.01));
  EXPECT_GT(db, 38.0);
}

TEST(DscFit, ReassignmentSeparatesEqualAlbedos) {
  // Two materials of the same colour that differ only in their lobe: k-means on the diffuse estimate cannot
  // tell them apart, the BRDF-error reassignment (Lensch et al.) has to.
  std::vector<Mat> mats = {den::synthetic_material(Ndf::Beckmann, 0.12, 4.0, {{0.3, 0.3, 0.3}}),
                           den::synthetic_material(Ndf::Beckmann, 0.40, 4.0, {{0.3, 0.3, 0.3}})};
  auto cap = den::make_synthetic_capture(
      den::SyntheticOptions().n_c(2).materials(mats).resolution(32).m(40).dtype(torch::kFloat64));
  auto fit = den::fit_dsc(den::test::prepared(cap.obs), den::BaselineOptions().n_c(2).seed(0));
  auto one_pass = den::fit_dsc(den::test::prepared(cap.obs), den::BaselineOptions().n_c(2).seed(0).max_iterations(1));
  auto truth = cap.z_true.argmax(1);
  auto agreement = [&](const den::FittedSvbrdf& f) {
    auto l = f.state().at("labels");
    const double same = (l == truth).to(torch::kFloat64).mean().item<double>();
    return std::max(same, 1.0 - same);  // up to the clusters' order
  };
  std::printf("  label agreement: k-means %.3f, after %lld passes %.3f (%s); MSE %.3e -> %.3e\n",
              agreement(*one_pass), static_cast<long long>(fit->iterations), agreement(*fit),
              fit->stop_reason.c_str(), one_pass->trace.back().mse, fit->trace.back().mse);
  EXPECT_EQ(one_pass->stop_reason, "iterations");
  EXPECT_LE(fit->trace.back().mse, one_pass->trace.back().mse);
  // Measured: k-means 0.534, after 5 passes 0.979 with MSE 1.1e-3 -> 2.0e-9. The points left over are ones whose
  // observations the two BRDFs render alike (no highlight of either lobe reaches them): they keep their label.
  EXPECT_LT(agreement(*one_pass), 0.8);
  EXPECT_GT(agreement(*fit), 0.95);
  EXPECT_LT(fit->trace.back().mse, 1e-6);
  auto alpha = std::get<0>(fit->state().at("alpha").sort());
  EXPECT_NEAR(alpha[0].item<double>(), 0.12, 0.012);
  EXPECT_NEAR(alpha[1].item<double>(), 0.40, 0.04);
}

TEST(DscFit, GreyColocatedCaptureFits) {
  // Co-located rig: P is [n_p, m, 1] (i = o = h, i.h = 1); grey: C = 1. The capture folds F0 into its table and
  // the fit folds it into k_s F0, so k_s still comes out as the material's.
  auto cap = den::make_synthetic_capture(den::SyntheticOptions()
                                             .rig(den::SyntheticRig::Colocated)
                                             .n_points(600)
                                             .m(30)
                                             .n_c(3)
                                             .channels(1)
                                             .materials(beckmann_materials())
                                             .dtype(torch::kFloat64));
  auto fit = den::fit_dsc(den::test::prepared(cap.obs), den::BaselineOptions().n_c(3).seed(1));
  const double db = render_psnr(fit->render(den::test::prepared(cap.obs)), cap.obs);
  std::printf("  co-located grey PSNR %.2f dB\n", db);
  EXPECT_GT(db, 85.0);  // measured 94.1 dB
  auto alpha = std::get<0>(fit->state().at("alpha").sort());
  auto mats = beckmann_materials();
  for (int64_t c = 0; c < 3; ++c) EXPECT_NEAR(alpha[c].item<double>(), mats[c].lobe().alpha, 0.1 * mats[c].lobe().alpha);
  // i.h = 1 hides F0 in k_s: it is held at the option's value, not fitted to rounding noise.
  EXPECT_TRUE(torch::equal(fit->state().at("f0"), torch::full({3}, 0.04, kF64)));
}

TEST(DscState, RoundTripAndBadStateNamesTheField) {
  auto cap = beckmann_capture();
  auto fit = den::fit_dsc(den::test::prepared(cap.obs), den::BaselineOptions().n_c(3).seed(0).max_iterations(1));
  auto state = fit->state();
  auto loaded = den::load_dsc(state);
  EXPECT_EQ(loaded->method(), "dsc");
  EXPECT_TRUE(torch::equal(loaded->render(den::test::prepared(cap.obs)), fit->render(den::test::prepared(cap.obs))));
  EXPECT_TRUE(torch::equal(loaded->weights(), fit->weights()));
  EXPECT_EQ(loaded->parameters(), fit->parameters());

  auto expect_error = [](std::map<std::string, torch::Tensor> s, const std::string& needle) {
    try {
      den::load_dsc(s);
      ADD_FAILURE() << "no error for " << needle;
    } catch (const c10::Error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  auto missing = state;
  missing.erase("alpha");
  expect_error(missing, "'alpha'");
  auto bad_ks = state;
  bad_ks["ks"] = torch::zeros({3, 2}, kF64);
  expect_error(bad_ks, "'ks' must be [3, 3]");
  auto bad_labels = state;
  bad_labels["labels"] = torch::full({5}, 7, torch::kInt64);
  expect_error(bad_labels, "'labels'");
  auto bad_f0 = state;
  bad_f0["f0"] = torch::zeros({2}, kF64);
  expect_error(bad_f0, "'f0' must be [3]");
  // Rendering other points than the fitted ones is an error naming obs.I.
  den::Observations few{cap.obs.I.narrow(0, 0, 10), cap.obs.P.narrow(0, 0, 10), cap.obs.L.narrow(0, 0, 10),
                        cap.obs.M.narrow(0, 0, 10)};
  EXPECT_THROW(loaded->render(den::test::prepared(few)), c10::Error);
}

TEST(DscModel, FusedLobeMomentsMatchTheTensorForm) {
  // Random geometry including the clamps' edges (cosines 0 and 1), three roughness values, 5000 observations
  // (three chunks of the fused kernel).
  torch::manual_seed(3);
  const int64_t n = 5000;
  auto cosines = [&] {
    auto c = torch::rand({n}, kF64);
    c.index_put_({torch::indexing::Slice(0, 10)}, 0.0);
    c.index_put_({torch::indexing::Slice(10, 20)}, 1.0);
    return c;
  };
  auto ci = cosines(), co = cosines(), ch = cosines();
  auto alphas = torch::tensor({0.02, 0.3, 1.0}, kF64);
  auto w1 = torch::rand({n, 12}, kF64), w2 = torch::rand({n, 9}, kF64);
  auto S = den::cook_torrance_lobe_moments(ci, co, ch, alphas, w1, w2);
  ASSERT_EQ(S.sizes(), (std::vector<int64_t>{3, 21}));
  auto base = den::cook_torrance_specular(ci.unsqueeze(0), co.unsqueeze(0), ch.unsqueeze(0), torch::ones({1, n}, kF64),
                                          alphas.unsqueeze(1), torch::ones({1}, kF64));  // F0 = 1: F = 1
  auto expected = torch::cat({base.mm(w1), (base * base).mm(w2)}, 1);
  const double rel = ((S - expected).abs() / expected.abs().clamp_min(1e-300)).max().item<double>();
  std::printf("  fused lobe moments: max rel err %.2e\n", rel);
  EXPECT_LT(rel, 1e-12);
  // The same bits whatever the thread count.
  const int threads = at::get_num_threads();
  at::set_num_threads(1);
  auto S1 = den::cook_torrance_lobe_moments(ci, co, ch, alphas, w1, w2);
  at::set_num_threads(2);
  auto S2 = den::cook_torrance_lobe_moments(ci, co, ch, alphas, w1, w2);
  at::set_num_threads(threads);
  EXPECT_TRUE(torch::equal(S1, S2));
  EXPECT_THROW(den::cook_torrance_lobe_moments(ci, co, ch.narrow(0, 0, 10), alphas, w1, w2), c10::Error);
  EXPECT_THROW(den::cook_torrance_lobe_moments(ci, co, ch, alphas, w1.narrow(0, 0, 10), w2), c10::Error);
}

TEST(DscModel, FusedPointErrorsMatchTheTensorForm) {
  // 50 points x 7 observations x 3 colours under 4 BRDFs, the cosines' clamp edges included.
  torch::manual_seed(4);
  const int64_t n_p = 50, m = 7, C = 3;
  std::array<torch::Tensor, 4> cos;
  for (auto& c : cos) {
    c = torch::rand({n_p, m}, kF64);
    c.index_put_({0, 0}, 0.0);
    c.index_put_({1, 1}, 1.0);
  }
  auto R = torch::rand({n_p, m, C}, kF64), Y = torch::rand({n_p, m, C}, kF64);
  auto kd = torch::rand({4, C}, kF64), ks = torch::rand({4, C}, kF64);
  auto alpha = torch::tensor({0.02, 0.1, 0.4, 1.0}, kF64), f0 = torch::tensor({0.04, 0.01, 1.0, 0.2}, kF64);
  auto E = den::cook_torrance_point_sse(cos, R, Y, kd, ks, alpha, f0);
  ASSERT_EQ(E.sizes(), (std::vector<int64_t>{4, n_p}));
  for (int64_t k = 0; k < 4; ++k) {
    auto spec = den::cook_torrance_specular(cos[0], cos[1], cos[2], cos[3], alpha[k], f0[k]);  // [n_p, m]
    auto rho = kd[k] / M_PI + ks[k] * spec.unsqueeze(-1);
    auto expected = (rho * R - Y).pow(2).sum(torch::IntArrayRef{1, 2});
    const double rel = ((E[k] - expected).abs() / expected.abs()).max().item<double>();
    EXPECT_LT(rel, 1e-12) << "BRDF " << k;
  }
  const int threads = at::get_num_threads();
  at::set_num_threads(1);
  auto E1 = den::cook_torrance_point_sse(cos, R, Y, kd, ks, alpha, f0);
  at::set_num_threads(2);
  auto E2 = den::cook_torrance_point_sse(cos, R, Y, kd, ks, alpha, f0);
  at::set_num_threads(threads);
  EXPECT_TRUE(torch::equal(E1, E2));
  EXPECT_THROW(den::cook_torrance_point_sse(cos, R, Y.narrow(0, 0, 10), kd, ks, alpha, f0), c10::Error);
}

TEST(DscModel, NormalisedBeckmannAndSmithMatchTheProjectModel) {
  // With i = o = n and F0 = 1 the specular factor is D / 4: check D against den::beckmann_ndf and its
  // normalisation, integral of D (h.n) dw = 2 pi integral D cos sin dtheta = 1.
  const int64_t N = 20000;
  auto theta = (torch::arange(N, kF64) + 0.5) * (M_PI / 2 / N);
  auto one = torch::ones({N}, kF64);
  for (double alpha : {0.05, 0.15, 0.5, 1.0}) {
    auto a = torch::full({1}, alpha, kF64);
    auto D = 4.0 * den::cook_torrance_specular(one, one, torch::cos(theta), one, a, torch::ones({1}, kF64));
    EXPECT_TRUE(torch::allclose(D, den::beckmann_ndf(theta, alpha), 1e-10, 1e-12)) << alpha;
    const double integral = (D * torch::cos(theta) * torch::sin(theta)).sum().item<double>() * 2 * M_PI *
                            (M_PI / 2 / N);
    EXPECT_NEAR(integral, 1.0, 1e-4) << alpha;
  }
  // Smith G1 of the Beckmann lobe vs the project's Ashikhmin shadowing of its table (docs/design.md 3): the same
  // quantity, up to the table's interpolation.
  const double alpha = 0.3;
  auto tables = den::make_brdf_tables(90, 64, torch::kFloat64);
  auto D = den::tabulate_ndf(90, [&](const torch::Tensor& t) { return den::beckmann_ndf(t, alpha); });
  auto cos_k = torch::linspace(0.05, 1.0, 20, kF64);
  auto S = den::shadowing(cos_k, D.view({90, 1, 1}), tables).view({20});
  // G1(i) / (i.n) with o = h = n: spec = D(0) G1(i) / (i.n) F / 4.
  auto ones = torch::ones({20}, kF64);
  auto spec = den::cook_torrance_specular(cos_k, ones, ones, ones, torch::full({1}, alpha, kF64),
                                          torch::ones({1}, kF64));
  auto G1 = spec * 4.0 / den::beckmann_ndf(torch::zeros({1}, kF64), alpha) * cos_k;
  const double err = (G1 - S).abs().max().item<double>();
  std::printf("  max |Smith G1 - Ashikhmin S| = %.2e\n", err);
  EXPECT_LT(err, 5e-3);
}

TEST(DscModel, FiniteAtExtremeGeometry) {
  // cos = 0 (grazing light, grazing view, h at the horizon), exactly 1, and negatives clamped to 0.
  auto c = torch::tensor({0.0, 1e-12, 1e-3, 0.5, 1.0, -0.2, 1.0 + 1e-12}, kF64);
  for (double alpha : {0.02, 0.3, 1.0}) {
    auto a = torch::full({1}, alpha, kF64), f0 = torch::full({1}, 0.04, kF64);
    auto combos = torch::cartesian_prod({c, c, c, c});  // [7^4, 4]
    auto s = den::cook_torrance_specular(combos.select(1, 0), combos.select(1, 1), combos.select(1, 2),
                                         combos.select(1, 3), a, f0);
    EXPECT_TRUE(torch::isfinite(s).all().item<bool>()) << alpha;
    EXPECT_TRUE((s >= 0).all().item<bool>()) << alpha;
  }
  // A fitted model rendered at such geometry: finite everywhere, zero where masked or i.n <= 0.
  auto cap = beckmann_capture();
  auto fit = den::fit_dsc(den::test::prepared(cap.obs), den::BaselineOptions().n_c(3).seed(0).max_iterations(1));
  const int64_t n_p = cap.obs.n_p(), m = 7;
  auto P = c.view({1, m, 1}).expand({n_p, m, 4}).contiguous();
  den::Observations ext{torch::zeros({n_p, m, 3}, kF64), P, torch::ones({n_p, m, 3}, kF64),
                        torch::ones({n_p, m}, torch::kBool)};
  auto I = fit->render(den::test::prepared(ext));
  EXPECT_TRUE(torch::isfinite(I).all().item<bool>());
  EXPECT_TRUE((I.select(1, 0) == 0).all().item<bool>());  // i.n = 0: no irradiance
  den::Observations colocated{ext.I, P.narrow(2, 0, 1).contiguous(), ext.L, ext.M};
  EXPECT_TRUE(torch::isfinite(fit->render(den::test::prepared(colocated))).all().item<bool>());
}

TEST(DscFit, FitsFresnelWhereTheRigShowsIt) {
  // Lights out to 88 degrees from the view: i.h reaches cos 44 degrees and (1 - i.h)^5 1.7e-3, so F moves by up
  // to 4 % (F0 0.04) or 0.7 % (F0 0.2) across the capture: enough to identify F0 on noise-free data. (Within 80
  // degrees F0 0.2 moves F by < 0.3 %, the size of the capture's tabulated-lobe error, and is not identified.)
  for (double f0 : {0.04, 0.2}) {
    auto cap = den::make_synthetic_capture(den::SyntheticOptions()
                                               .n_c(3)
                                               .materials(beckmann_materials(f0))
                                               .layout(den::SyntheticLayout::Regions)
                                               .resolution(40)
                                               .m(40)
                                               .max_light_angle(88.0)
                                               .dtype(torch::kFloat64));
    // Start F0 far from the truth: the fit has to move it.
    auto fit = den::fit_dsc(den::test::prepared(cap.obs), den::BaselineOptions().n_c(3).seed(0).f0(0.5));
    auto fitted = fit->state().at("f0");
    ASSERT_EQ(fitted.sizes(), (std::vector<int64_t>{3}));
    const double rel = (fitted / f0 - 1.0).abs().max().item<double>();
    std::printf("  F0 %.2f: fitted %.4f %.4f %.4f (max rel err %.2e)\n", f0, fitted[0].item<double>(),
                fitted[1].item<double>(), fitted[2].item<double>(), rel);
    // Measured (seed 0): max rel err 9.1e-3 (F0 0.04) and 3.5e-2 (F0 0.2).
    EXPECT_LT(rel, 0.10);
  }
}
