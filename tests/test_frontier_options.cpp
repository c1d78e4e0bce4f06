// The fits `den bench frontier` runs (train/app/frontier.h): den's methods as den fit runs them, its epoch cap
// included; the baselines without a cap on their iterations.
#include <den/train/app/frontier.h>

#include <gtest/gtest.h>

#include <string>

namespace {

TEST(FrontierOptions, DensMethodsRunWithDenFitsEpochCapAndTheBudget) {
  const int64_t cap = den::TrainerOptions().epochs();
  for (const std::string m : {"den", "rden", "den-kmeans", "den-unrefined"}) {
    const auto o = den::frontier_run_options(den::FrontierFit(m, 37.5).data("some/folder").seed(3));
    EXPECT_EQ(o.trainer().epochs(), cap) << m;
    EXPECT_EQ(o.trainer().seconds(), 37.5) << m;
    EXPECT_EQ(o.trainer().seed(), 3u) << m;
    EXPECT_EQ(o.data(), "some/folder") << m;
    EXPECT_FALSE(o.progress()) << m;
  }
}

TEST(FrontierOptions, DensVariantsDropOnlyTheirOwnStep) {
  const den::RunOptions defaults;
  const auto den = den::frontier_run_options(den::FrontierFit("den", 10));
  EXPECT_EQ(den.method(), den::Method::Den);
  EXPECT_EQ(den.io_start(), defaults.io_start());
  EXPECT_EQ(den.refine_weights(), defaults.refine_weights());
  const auto kmeans = den::frontier_run_options(den::FrontierFit("den-kmeans", 10));
  EXPECT_EQ(kmeans.method(), den::Method::Den);
  EXPECT_EQ(kmeans.io_start(), 0);
  EXPECT_TRUE(kmeans.refine_weights());
  const auto unrefined = den::frontier_run_options(den::FrontierFit("den-unrefined", 10));
  EXPECT_EQ(unrefined.method(), den::Method::Den);
  EXPECT_EQ(unrefined.io_start(), defaults.io_start());
  EXPECT_FALSE(unrefined.refine_weights());
}

TEST(FrontierOptions, BaselinesRunWithoutAnIterationCap) {
  for (const std::string m : {"io", "dsc", "acls"}) {
    const auto o = den::frontier_run_options(den::FrontierFit(m, 20));
    EXPECT_EQ(o.method(), den::parse_method(m));
    EXPECT_EQ(o.trainer().epochs(), den::kFrontierBaselineIterations) << m;
    EXPECT_GT(o.trainer().epochs(), den::TrainerOptions().epochs()) << m;
    EXPECT_EQ(o.trainer().seconds(), 20.0) << m;
  }
}

TEST(FrontierOptions, DenEpochsLiftsDensCapAndLeavesTheBaselines) {
  EXPECT_EQ(den::frontier_run_options(den::FrontierFit("den", 20).den_epochs(1000000)).trainer().epochs(), 1000000);
  EXPECT_EQ(den::frontier_run_options(den::FrontierFit("den-kmeans", 20).den_epochs(50)).trainer().epochs(), 50);
  EXPECT_EQ(den::frontier_run_options(den::FrontierFit("io", 20).den_epochs(50)).trainer().epochs(),
            den::kFrontierBaselineIterations);
}

TEST(FrontierOptions, AnUnknownMethodOrABadBudgetIsRefusedByName) {
  try {
    den::frontier_run_options(den::FrontierFit("dne", 10));
    FAIL() << "an unknown method was taken";
  } catch (const c10::Error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("'dne'"), std::string::npos) << what;
    EXPECT_NE(what.find("den-kmeans"), std::string::npos) << what;  // the list of what it takes
  }
  EXPECT_THROW(den::frontier_run_options(den::FrontierFit("den", 0)), c10::Error);
  EXPECT_THROW(den::frontier_run_options(den::FrontierFit("den", 10).den_epochs(-1)), c10::Error);
}

}  // namespace
