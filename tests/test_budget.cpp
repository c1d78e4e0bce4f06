// Time budgets: every method stops when its budget ends, part-way through a step if need be, and leaves a
// valid fit (no worse than its start) that says why it stopped. The timing itself (within 5 % of the budget) is
// measured by `den bench frontier`, not here: a unit test on a loaded machine cannot time reliably.
#include <gtest/gtest.h>

#include <den/train/app/run.h>

#include <cmath>

namespace {
class Budgeted : public ::testing::TestWithParam<std::string> {};

TEST_P(Budgeted, ABudgetShorterThanOneStepEndsTheFitWithAValidResult) {
  at::set_num_threads(2);
  const auto j = den::run_fit(den::RunOptions().method(den::parse_method(GetParam())).progress(false).trainer(
      den::TrainerOptions().epochs(1000000).seconds(0.02).seed(0)));
  EXPECT_EQ(j.at("stop_reason"), "seconds");
  EXPECT_TRUE(std::isfinite(j.at("psnr_db").get<double>()));
  EXPECT_TRUE(std::isfinite(j.at("psnr_test_db").get<double>()));
  // A step cut short keeps what it finished: never worse than the k-means start (1e-6 dB: rounding).
  EXPECT_GE(j.at("psnr_db").get<double>(), j.at("psnr_init_db").get<double>() - 1e-6);
  EXPECT_LT(j.at("epochs").get<int64_t>(), 1000000);
  // The reported time is the whole fit's, its start included.
  EXPECT_GE(j.at("seconds").get<double>(), j.at("timings").at("train_s").get<double>());
}

INSTANTIATE_TEST_SUITE_P(Methods, Budgeted, ::testing::Values("den", "io", "acls", "dsc"),
                         [](const ::testing::TestParamInfo<std::string>& info) { return info.param; });
}  // namespace
