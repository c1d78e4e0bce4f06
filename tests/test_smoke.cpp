#include <gtest/gtest.h>
#include <den/brdf/ndf_table.h>
TEST(Smoke, Builds) { EXPECT_EQ(den::ndf_sample_angles(4).size(0), 4); }
