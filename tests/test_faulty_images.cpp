// Images the scene cannot explain: found after a first short fit by the robust statistic of
// train/app/faulty_images.h, reported, and left out unless kept.
#include <den/train/app/faulty_images.h>
#include <den/train/app/run.h>

#include "test_support.h"

#include <gtest/gtest.h>

#include <fstream>

namespace {

den::Capture builtin() { return den::load_capture("", den::CaptureOptions()); }

/// Images 5 and 20 photographed wrongly: one at twice the exposure, one under another image's light.
den::Capture with_faults(den::Capture c) {
  c.obs.I = c.obs.I.clone();
  c.obs.I.select(1, 5).mul_(2.0);
  c.obs.I.select(1, 20).copy_(c.obs.I.select(1, 33));
  return c;
}

}  // namespace

TEST(FaultyImages, CleanCaptureHasNone) {
  const auto c = builtin();
  const auto split = den::split_capture(c, 8);
  const auto f = den::find_faulty_images(c, split);
  EXPECT_TRUE(f.screened);
  EXPECT_TRUE(f.images.empty()) << "max z " << *std::max_element(f.z.begin(), f.z.end());
}

TEST(FaultyImages, OverexposedAndWronglyLitImagesAreFound) {
  const auto c = with_faults(builtin());
  const auto split = den::split_capture(c, 8);
  const auto f = den::find_faulty_images(c, split);
  ASSERT_TRUE(f.screened);
  EXPECT_EQ(f.images, (std::vector<int64_t>{5, 20}))
      << "z of image 5: " << f.z[5] << ", of image 20: " << f.z[20];
  const auto j = den::faulty_images_json(f, c, split, den::FaultyImageOptions(), false);
  ASSERT_EQ(j["images"].size(), 2u);
  EXPECT_EQ(j["images"][0]["name"], c.image_names[5]);
  EXPECT_GT(j["images"][1]["z"].get<double>(), den::FaultyImageOptions().threshold());
}

TEST(FaultyImages, TooFewImagesAreNotScreened) {
  auto c = builtin();
  c.obs = den::select_images(c.obs, {0, 1, 2, 3, 4, 5, 6, 7});
  c.image_names.resize(8);
  const auto f = den::find_faulty_images(c, den::split_capture(c, 0));
  EXPECT_FALSE(f.screened);
  EXPECT_TRUE(f.images.empty());
}

TEST(FaultyImages, FitLeavesThemOutAndSaysSoOrKeepsThemWhenAsked) {
  den::test::TempDir dir;
  const auto options = den::RunOptions().trainer(den::TrainerOptions().epochs(2).seconds(0)).progress(false);
  const auto pc = den::prepare_capture(with_faults(builtin()), options);
  for (int64_t j : {5, 20}) {
    EXPECT_FALSE(pc.split.held_out(j));
    EXPECT_EQ(std::count(pc.split.train.begin(), pc.split.train.end(), j), 0) << "image " << j << " trained on";
  }
  EXPECT_EQ(pc.split.train.size() + pc.split.test.size(), 38u);
  const auto j = den::run_fit(den::RunOptions(options).out(dir.path.string()), pc);
  EXPECT_EQ(j["faulty_images"]["images"].size(), 2u);
  EXPECT_FALSE(j["faulty_images"]["kept"].get<bool>());
  EXPECT_EQ(j["n_train_images"].get<int64_t>() + j["n_test_images"].get<int64_t>(), 38);
  nlohmann::json model;
  std::ifstream(dir.file("model.json")) >> model;
  EXPECT_EQ(model["excluded_images"], nlohmann::json({5, 20}));

  const auto kept = den::prepare_capture(with_faults(builtin()), den::RunOptions(options).keep_faulty_images(true));
  EXPECT_EQ(kept.split.train.size() + kept.split.test.size(), 40u);
  EXPECT_EQ(kept.report["faulty_images"]["images"].size(), 2u);
  EXPECT_TRUE(kept.report["faulty_images"]["kept"].get<bool>());
}
