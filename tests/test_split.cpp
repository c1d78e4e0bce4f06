// The held-out split: the rotated default spreads the held-out images over every column of a light grid; the
// plain stride split is there for comparison; faulty images leave both splits.
#include <den/train/app/run.h>

#include <gtest/gtest.h>

#include <set>

TEST(HeldOutSplit, RotatedSplitHoldsOutEveryColumnOfTheLightGrid) {
  // DiLiGenT: 96 lights stored row by row on a 12 x 8 grid.
  const auto test = den::held_out_images(96, 8);
  ASSERT_EQ(test.size(), 12u);
  std::set<int64_t> columns, rows;
  for (int64_t j : test) {
    columns.insert(j % 8);
    rows.insert(j / 8);
  }
  EXPECT_EQ(columns.size(), 8u) << "every column of the grid is held out at least once";
  EXPECT_EQ(rows.size(), 12u) << "one image per row";
  EXPECT_EQ(test.front(), 7);  // row 0: the last column, row 1: the one before it
  EXPECT_EQ(test[1], 14);
}

TEST(HeldOutSplit, StrideSplitIsTheOldEveryEighthImage) {
  const auto test = den::held_out_images(96, 8, "stride");
  ASSERT_EQ(test.size(), 12u);
  for (size_t k = 0; k < test.size(); ++k) EXPECT_EQ(test[k], static_cast<int64_t>(8 * k + 7));
  EXPECT_TRUE(den::held_out_images(96, 0).empty());
  EXPECT_THROW(den::held_out_images(96, 8, "diagonal"), c10::Error);
}

TEST(HeldOutSplit, ExcludedImagesLeaveBothSplitsAndTheirPreparedColumns) {
  auto capture = den::load_capture("", den::CaptureOptions());
  const auto full = den::split_capture(capture, 8);
  const std::vector<int64_t> excluded{full.test.front(), full.train.front(), full.train[3]};
  const auto split = den::split_capture(capture, 8, "rotated", excluded);
  EXPECT_EQ(split.train.size(), full.train.size() - 2);
  EXPECT_EQ(split.test.size(), full.test.size() - 1);
  for (int64_t j : excluded) {
    EXPECT_EQ(std::count(split.train.begin(), split.train.end(), j), 0);
    EXPECT_EQ(std::count(split.test.begin(), split.test.end(), j), 0);
  }
  ASSERT_EQ(split.prep_train.m(), static_cast<int64_t>(split.train.size()));
  // Column k of the prepared training split is still image split.train[k].
  for (size_t k = 0; k < split.train.size(); ++k)
    EXPECT_TRUE(torch::equal(split.prep_train.target.select(1, k), split.image(split.train[k]).target.select(1, 0)));
  const auto prep = den::prepare(capture.obs, capture.brdf);
  EXPECT_TRUE(torch::equal(split.prep_test.target.select(1, 0), prep.target.select(1, split.test.front())));
}
