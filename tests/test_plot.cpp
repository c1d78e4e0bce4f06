// PNG plots through gnuplot (den/io/plot.h): a real PNG when gnuplot is there, a reason when it is not.
#include <gtest/gtest.h>

#include <den/io/plot.h>

#include "test_support.h"

#include <cstdlib>
#include <fstream>

TEST(PlotPng, WritesAPngFromALongFormatCsv) {
  if (std::system("command -v gnuplot > /dev/null 2>&1") != 0)
    GTEST_SKIP() << "gnuplot is not installed (scripts/setup.sh installs gnuplot-nox)";
  den::test::TempDir dir("den_plot");
  den::test::write_text(dir.file("c.csv"), "method,seconds,rmse\nio,0,1\nio,1,0.5\nden,0,1\nden,1,0.25\n");
  const auto png = dir.file("c.png");
  const auto why = den::plot_png(png, {{"IO", dir.file("c.csv"), 2, 3, 1, "io"}, {"DEN", dir.file("c.csv"), 2, 3, 1, "den"}},
                                 {"t", "seconds", "rmse", true, false});
  ASSERT_EQ(why, "");
  std::ifstream f(png, std::ios::binary);
  char sig[8] = {};
  f.read(sig, 8);
  EXPECT_EQ(std::string(sig + 1, 3), "PNG");
  EXPECT_FALSE(std::filesystem::exists(png + ".gp"));  // the script is removed after a successful plot
}

TEST(PlotPng, ReportsWhyNothingWasDrawn) {
  EXPECT_NE(den::plot_png("/nonexistent-dir/x.png", {}, {}), "");
  if (std::system("command -v gnuplot > /dev/null 2>&1") != 0) GTEST_SKIP() << "gnuplot is not installed";
  EXPECT_NE(den::plot_png("/nonexistent-dir/x.png", {{"a", "/nonexistent.csv", 1, 2}}, {}), "");
}
