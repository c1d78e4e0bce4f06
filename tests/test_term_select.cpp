// Terms chosen per scene: select_terms keeps the terms a capture was made with and drops the
// ones it was made without, and says so in its report (and so in metrics.json).
#include <den/data/geometry.h>
#include <den/data/synthetic.h>
#include <den/train/app/term_select.h>
#include <den/train/tabulated_fit.h>

#include <gtest/gtest.h>

#include <cstdlib>
#include <iostream>

namespace {

/// The built-in capture's three materials and weights, rendered under `made_with` (S, F) on a rig whose lights
/// and views are spread over the whole hemisphere of each point (polar angles to 85 degrees, any azimuth), so
/// that theta_d reaches grazing angles, where F and S show; F0 0.5 makes F's rise a visible part of the lobe.
den::Capture capture_made_with(bool shadowing, bool fresnel) {
  const auto brdf = den::BrdfOptions().shadowing(shadowing).fresnel(fresnel);
  auto s = den::make_synthetic_capture(
      den::SyntheticOptions().n_c(3).m(48).materials(den::default_synthetic_materials(3, 0.5)).brdf(brdf));
  const int64_t n_p = s.obs.n_p(), m = s.obs.m();
  auto gen = at::detail::createCPUGenerator(7);
  auto direction = [&] {
    auto theta = torch::rand({n_p * m}, gen, torch::kFloat64) * (85.0 * M_PI / 180.0);
    auto phi = torch::rand({n_p * m}, gen, torch::kFloat64) * (2 * M_PI);
    return den::spherical_direction(theta, phi).view({n_p, m, 3});
  };
  const auto n = torch::tensor({0.0, 0.0, 1.0}, torch::kFloat64).view({1, 1, 3});
  den::Capture c;
  c.name = c.source = "terms test capture";
  c.brdf = s.brdf;
  c.f0 = 0.5;
  c.obs.P = den::cosines_from_directions(n, direction(), direction()).to(torch::kFloat32).contiguous();
  c.obs.L = torch::ones({n_p, m, 3}, torch::kFloat32);
  c.obs.M = torch::ones({n_p, m}, torch::kBool);
  c.obs.I = torch::zeros({n_p, m, 3}, torch::kFloat32);
  const auto truth = den::make_tabulated_fit("truth", s.z_true, den::TabulatedSvbrdf(s.B_true, 0.5, s.brdf));
  c.obs.I = truth->render(den::prepare(c.obs, c.brdf)).contiguous();
  for (int64_t j = 0; j < m; ++j) c.image_names.push_back("light" + std::to_string(j));
  return c;
}

struct Made {
  bool shadowing, fresnel;
};

class TermSelect : public ::testing::TestWithParam<Made> {};

TEST_P(TermSelect, PicksTheTermsTheCaptureWasMadeWith) {
  const auto made = GetParam();
  const auto c = capture_made_with(made.shadowing, made.fresnel);
  const auto choice = den::select_terms(c, den::RunOptions().n_c(3));
  const auto& chosen = choice.report["chosen"];
  if (std::getenv("DEN_PRINT_TERMS")) std::cerr << choice.report.dump(1) << "\n";
  EXPECT_EQ(chosen["shadowing"].get<bool>(), made.shadowing) << choice.report.dump(1);
  EXPECT_EQ(chosen["fresnel"].get<bool>(), made.fresnel) << choice.report.dump(1);
  EXPECT_EQ(choice.capture.brdf.shadowing(), made.shadowing);
  EXPECT_EQ(choice.options.brdf().fresnel(), made.fresnel);
  EXPECT_GE(choice.report["candidates"].size(), 3u);  // the full model, then S off, then F off
  EXPECT_FALSE(chosen["visibility"].get<bool>());     // no geometry, no V
}

INSTANTIATE_TEST_SUITE_P(Captures, TermSelect,
                         ::testing::Values(Made{true, true}, Made{false, true}, Made{true, false}, Made{false, false}),
                         [](const ::testing::TestParamInfo<Made>& info) {
                           return std::string(info.param.shadowing ? "WithS" : "NoS") +
                                  (info.param.fresnel ? "WithF" : "NoF");
                         });

}  // namespace

TEST(TermSelectFit, ModelAutoSaysWhatItChoseInTheMetrics) {
  const auto options = den::RunOptions()
                           .auto_terms(true)
                           .trainer(den::TrainerOptions().epochs(2).seconds(0))
                           .progress(false);
  const auto j = den::run_fit(options);
  ASSERT_TRUE(j.contains("terms")) << "metrics.json has no terms";
  const auto& chosen = j["terms"]["chosen"];
  EXPECT_EQ(chosen["shadowing"].get<bool>(), j["shadowing"].get<bool>());
  EXPECT_EQ(chosen["fresnel"].get<bool>(), j["fresnel"].get<bool>());
  EXPECT_EQ(chosen["n_c"].get<int64_t>(), j["n_c"].get<int64_t>());
  EXPECT_EQ(chosen["n_s"].get<int64_t>(), j["n_s"].get<int64_t>());
  EXPECT_GE(j["terms"]["candidates"].size(), 4u);
  for (const auto& c : j["terms"]["candidates"]) EXPECT_GT(c["rmse_validation"].get<double>(), 0.0);
}
