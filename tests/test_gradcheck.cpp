// The explicit backward passes of RP and DM against autograd and finite differences (float64), per case.
#include <gtest/gtest.h>

#include <den/util/finite_difference.h>
#include <den/modules/gradcheck.h>
#include <den/modules/reprojection_function.h>

namespace {

std::vector<den::LayerCase> all_cases() {
  std::vector<den::LayerCase> cases = {
      den::random_layer_case(8, 6, 3, 3, den::BrdfOptions(), torch::kFloat64, 7)};
  auto extremes = den::extreme_layer_cases(torch::kFloat64, 7);
  cases.insert(cases.end(), extremes.begin(), extremes.end());
  return cases;
}

class LayerGradient : public ::testing::TestWithParam<den::LayerCase> {};

std::string case_name(const ::testing::TestParamInfo<den::LayerCase>& info) {
  std::string s;
  for (char c : info.param.name) s += std::isalnum(static_cast<unsigned char>(c)) ? c : 'X';
  return s;
}

TEST_P(LayerGradient, ReprojectionMatchesAutogradAndFiniteDifferences) {
  auto r = den::check_reprojection(GetParam(), den::GradcheckOptions());
  EXPECT_LE(r.rel_err_autograd, 1e-9);
  EXPECT_LE(r.rel_err_fd, 1e-5);
  if (GetParam().exact_fd_resolvable) EXPECT_LE(r.rel_err_exact_fd, 1e-5);
}

TEST_P(LayerGradient, DistanceMeasureMatchesAutogradAndFiniteDifferences) {
  auto r = den::check_distance_measure(GetParam(), den::GradcheckOptions());
  EXPECT_LE(r.rel_err_autograd, 1e-9);
  EXPECT_LE(r.rel_err_fd, 1e-5);
  if (GetParam().exact_fd_resolvable) EXPECT_LE(r.rel_err_exact_fd, 1e-5);
}

INSTANTIATE_TEST_SUITE_P(Cases, LayerGradient, ::testing::ValuesIn(all_cases()), case_name);

TEST(Gradcheck, ShadowingMakesEq11DifferFromExact) {
  // Eq. 11 holds S fixed: with shadowing on, its B* gradient must differ from the exact one (else the exact
  // mode would not be exercising S at all), and without shadowing the two coincide.
  auto on = den::random_layer_case(8, 6, 3, 3, den::BrdfOptions().n_s(16).n_t(8), torch::kFloat64, 3);
  auto off = den::random_layer_case(8, 6, 3, 3, den::BrdfOptions().n_s(16).n_t(8).shadowing(false), torch::kFloat64, 3);
  EXPECT_GT(den::check_reprojection(on, den::GradcheckOptions()).eq11_vs_exact, 1e-4);
  EXPECT_LE(den::check_reprojection(off, den::GradcheckOptions()).eq11_vs_exact, 1e-12);
}

TEST(Gradcheck, DetectsAWrongGradient) {
  // check_reprojection on a layer with den's forward and a backward off by 1e-3 in every entry of dB (the added
  // term is zero in value): flagged against autograd and against finite differences, where den's layer passes.
  const auto c = den::random_layer_case(8, 6, 3, 3, den::BrdfOptions().n_s(16).n_t(8), torch::kFloat64, 3);
  const den::GradcheckOptions options;
  const auto right = den::check_reprojection(c, options);
  EXPECT_LE(right.rel_err_autograd, options.tol_autograd());
  EXPECT_LE(right.rel_err_fd, options.tol_fd());
  const auto wrong = den::check_reprojection(
      c, options,
      [](const torch::Tensor& z, const torch::Tensor& B, const den::TabulatedSvbrdf& model,
         const den::PreparedObservations& obs) {
        return den::reprojection(z, B, model, obs) + 1e-3 * (B.sum() - B.sum().detach());
      });
  EXPECT_GT(wrong.rel_err_autograd, options.tol_autograd());
  EXPECT_GT(wrong.rel_err_fd, options.tol_fd());
  // The measure itself: a gradient off by 1e-6 relative reads 1e-6, an equal one 0.
  auto a = torch::rand({50}, torch::kFloat64) + 1.0;
  EXPECT_NEAR(den::max_relative_error(a * (1 + 1e-6), a), 1e-6, 1e-9);
  EXPECT_EQ(den::max_relative_error(a, a), 0.0);
}

}  // namespace
