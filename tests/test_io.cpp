// Image and array I/O (den/io): PNG 8/16-bit and EXR multi-channel round trips, MAT-file orientation, numeric
// tables, and that bad files give a c10::Error naming the file.
#include <gtest/gtest.h>

#include "test_support.h"

#include <den/io/exr.h>
#include <den/io/files.h>
#include <den/io/mat.h>
#include <den/io/png.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <unistd.h>

namespace {
namespace fs = std::filesystem;

using TempDir = den::test::TempDir;
using den::test::write_text;
using den::test::expect_error_with;

torch::Tensor random_image(int64_t h, int64_t w, int64_t c, uint64_t seed) {
  torch::manual_seed(seed);
  // Spill outside [0, 1] on purpose: the writer clamps.
  return torch::rand({h, w, c}, torch::kFloat64) * 1.2 - 0.1;
}

TEST(IoPng, RoundTrip8BitWithinHalfStep) {
  TempDir dir;
  for (int64_t c : {1, 2, 3, 4}) {
    auto img = random_image(7, 11, c, c);
    const auto path = dir.file("img" + std::to_string(c) + ".png");
    den::write_png(path, img, den::PngWriteOptions().bit_depth(8));
    auto back = den::read_png(path, torch::kFloat64);
    EXPECT_EQ(back.bit_depth, 8);
    ASSERT_EQ(back.pixels.sizes().vec(), (std::vector<int64_t>{7, 11, c}));
    const double err = (back.pixels - img.clamp(0, 1)).abs().max().item<double>();
    EXPECT_LE(err, 0.5 / 255 + 1e-12) << "C = " << c;
    // Values are exactly k / 255.
    auto k = back.pixels * 255.0;
    EXPECT_LE((k - k.round()).abs().max().item<double>(), 1e-9);
    EXPECT_FALSE(den::is_regular_file(den::temporary_path(path))) << "the temporary must be gone";
    auto info = den::read_png_info(path);
    EXPECT_EQ(info.height, 7);
    EXPECT_EQ(info.width, 11);
    EXPECT_EQ(info.channels, c);
    EXPECT_EQ(info.bit_depth, 8);
  }
}

TEST(IoPng, RoundTrip16BitWithinHalfStep) {
  TempDir dir;
  for (int64_t c : {1, 3, 4}) {
    auto img = random_image(9, 5, c, 10 + c);
    const auto path = dir.file("img16_" + std::to_string(c) + ".png");
    den::write_png(path, img, den::PngWriteOptions().bit_depth(16));
    auto back = den::read_png(path, torch::kFloat64);
    EXPECT_EQ(back.bit_depth, 16);
    ASSERT_EQ(back.pixels.sizes().vec(), (std::vector<int64_t>{9, 5, c}));
    EXPECT_LE((back.pixels - img.clamp(0, 1)).abs().max().item<double>(), 0.5 / 65535 + 1e-12) << "C = " << c;
    // Rewriting what was read is lossless (exact k / 65535 survive), also through float32.
    den::write_png(path, back.pixels.to(torch::kFloat32), den::PngWriteOptions().bit_depth(16));
    auto again = den::read_png(path, torch::kFloat64);
    EXPECT_TRUE(torch::equal(again.pixels, back.pixels));
  }
}

TEST(IoPng, FullScaleAndExtremes) {
  TempDir dir;
  auto img = torch::tensor({0.0, 1.0, 0.5, 1.0 / 65535}, torch::kFloat64).reshape({1, 4, 1});
  const auto path = dir.file("x.png");
  den::write_png(path, img, den::PngWriteOptions().bit_depth(16));
  auto back = den::read_png(path, torch::kFloat64).pixels.flatten();
  EXPECT_EQ(back[0].item<double>(), 0.0);
  EXPECT_EQ(back[1].item<double>(), 1.0);
  EXPECT_NEAR(back[2].item<double>(), 32768.0 / 65535, 1e-15);  // 0.5 * 65535 = 32767.5 rounds up
  EXPECT_NEAR(back[3].item<double>(), 1.0 / 65535, 1e-15);
}

TEST(IoPng, MissingFileNamesPath) {
  TempDir dir;
  const auto path = dir.file("does_not_exist.png");
  expect_error_with([&] { den::read_png(path); }, {path, "no such file"});
  expect_error_with([&] { den::read_png_info(path); }, {path});
}

TEST(IoPng, NonPngFileNamesPath) {
  TempDir dir;
  const auto path = dir.file("fake.png");
  write_text(path, "this is not a PNG file at all");
  expect_error_with([&] { den::read_png(path); }, {path, "not a PNG"});
  const auto empty = dir.file("empty.png");
  write_text(empty, "");
  expect_error_with([&] { den::read_png(empty); }, {empty, "not a PNG"});
}

TEST(IoPng, TruncatedFileNamesPath) {
  TempDir dir;
  const auto path = dir.file("full.png");
  den::write_png(path, random_image(64, 64, 3, 3), den::PngWriteOptions().compression_level(0));
  std::ifstream in(path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto cut = dir.file("cut.png");
  write_text(cut, bytes.substr(0, bytes.size() / 2));
  expect_error_with([&] { den::read_png(cut); }, {cut, "cannot decode"});
  // A corrupted header chunk (bad CRC in IHDR) is an error, not a crash.
  bytes[20] ^= 0x5a;
  const auto bad = dir.file("bad.png");
  write_text(bad, bytes);
  expect_error_with([&] { den::read_png(bad); }, {bad});
}

TEST(IoPng, WriteRejectsBadInput) {
  TempDir dir;
  const auto path = dir.file("out.png");
  expect_error_with([&] { den::write_png(path, torch::zeros({4, 4})); }, {path, "[H, W, C]"});
  expect_error_with([&] { den::write_png(path, torch::zeros({4, 4, 5})); }, {path, "C in 1..4"});
  expect_error_with([&] { den::write_png(path, torch::zeros({4, 4, 3}), den::PngWriteOptions().bit_depth(12)); },
                    {path, "bit_depth"});
  auto nan = torch::zeros({2, 2, 3});
  nan[0][0][0] = std::numeric_limits<float>::quiet_NaN();
  expect_error_with([&] { den::write_png(path, nan); }, {path, "NaN"});
  expect_error_with([&] { den::write_png(dir.file("no_such_dir/out.png"), torch::zeros({2, 2, 3})); },
                    {"no_such_dir/out.png"});
  EXPECT_FALSE(den::is_regular_file(path));
}

TEST(IoExr, MultiChannelFloatRoundTripIsExact) {
  TempDir dir;
  torch::manual_seed(5);
  const int64_t H = 13, W = 17;
  // Values of every scale, negatives, and a few specials: float channels must be bit-exact.
  auto img = torch::randn({H, W, 5}, torch::kFloat32) * torch::pow(10.0, torch::randint(-20, 20, {H, W, 5})).to(torch::kFloat32);
  img[0][0][0] = std::numeric_limits<float>::infinity();
  img[0][1][1] = 0.0f;
  const std::vector<std::string> names{"z_0", "z_1", "albedo.R", "albedo.G", "A"};
  for (auto comp : {den::ExrCompression::None, den::ExrCompression::Zip, den::ExrCompression::Piz}) {
    const auto path = dir.file("maps.exr");
    den::write_exr(path, img, names, den::ExrWriteOptions().compression(comp));
    EXPECT_FALSE(den::is_regular_file(den::temporary_path(path)));
    auto back = den::read_exr(path);
    ASSERT_EQ(back.pixels.sizes().vec(), (std::vector<int64_t>{H, W, 5}));
    ASSERT_EQ(back.channel_names.size(), 5u);
    for (size_t k = 0; k < names.size(); ++k) {
      EXPECT_TRUE(torch::equal(back.channel(names[k]), img.select(2, k))) << names[k];
      EXPECT_EQ(back.channel_types[back.channel_index(names[k])], den::ExrPixelType::Float);
    }
  }
}

TEST(IoExr, HalfChannelsWithinHalfPrecision) {
  TempDir dir;
  torch::manual_seed(6);
  auto img = torch::rand({8, 6, 3}, torch::kFloat64) * 100.0;
  const auto path = dir.file("half.exr");
  den::write_exr(path, img, {"R", "G", "B"},
                 den::ExrWriteOptions().channel_types({den::ExrPixelType::Half, den::ExrPixelType::Float,
                                                       den::ExrPixelType::Half}));
  auto back = den::read_exr(path);
  EXPECT_EQ(back.channel_names, (std::vector<std::string>{"B", "G", "R"}));  // OpenEXR sorts by name
  EXPECT_EQ(back.channel_types[back.channel_index("R")], den::ExrPixelType::Half);
  EXPECT_EQ(back.channel_types[back.channel_index("G")], den::ExrPixelType::Float);
  auto f32 = img.to(torch::kFloat32);
  EXPECT_TRUE(torch::equal(back.channel("G"), f32.select(2, 1)));
  // Half: 11 significant bits, relative error <= 2^-11.
  auto rel = ((back.channel("R") - f32.select(2, 0)).abs() / f32.select(2, 0).abs().clamp_min(1e-3)).max();
  EXPECT_LE(rel.item<double>(), std::ldexp(1.0, -11) * 1.0001);
  expect_error_with([&] { back.channel("Q"); }, {"'Q'", "B, G, R"});
}

TEST(IoExr, ErrorsNameTheFile) {
  TempDir dir;
  const auto path = dir.file("x.exr");
  expect_error_with([&] { den::read_exr(path); }, {path, "no such file"});
  write_text(path, "not an exr");
  expect_error_with([&] { den::read_exr(path); }, {path, "cannot read the EXR"});
  auto img = torch::zeros({2, 2, 2});
  expect_error_with([&] { den::write_exr(dir.file("a.exr"), img, {"R"}); }, {"a.exr", "one name per channel"});
  expect_error_with([&] { den::write_exr(dir.file("a.exr"), img, {"R", "R"}); }, {"a.exr", "'R' appears twice"});
  expect_error_with([&] { den::write_exr(dir.file("a.exr"), img, {"R", ""}); }, {"a.exr", "empty"});
  expect_error_with([&] { den::write_exr(dir.file("a.exr"), torch::zeros({2, 2}), {"R"}); }, {"a.exr", "[H, W, K]"});
  expect_error_with([&] { den::write_exr(dir.file("nodir/a.exr"), img, {"R", "G"}); }, {"nodir/a.exr"});
  EXPECT_FALSE(den::is_regular_file(dir.file("nodir/a.exr.tmp")));
}

TEST(IoExr, AtomicReplaceKeepsOldFileOnFailure) {
  TempDir dir;
  const auto path = dir.file("keep.exr");
  den::write_exr(path, torch::ones({2, 2, 1}), {"Y"});
  // A failing write (bad names) must leave the previous file intact and no temporary behind.
  EXPECT_THROW(den::write_exr(path, torch::zeros({2, 2, 2}), {"Y", "Y"}), c10::Error);
  EXPECT_TRUE(torch::equal(den::read_exr(path).channel("Y"), torch::ones({2, 2})));
  EXPECT_FALSE(den::is_regular_file(den::temporary_path(path)));
}

TEST(IoMat, RoundTripKeepsMatlabOrientation) {
  TempDir dir;
  const auto path = dir.file("a.mat");
  // A(r, c, k) = 100 r + 10 c + k, distinct everywhere: a transposed or permuted read cannot pass.
  auto r = torch::arange(4, torch::kFloat64).view({4, 1, 1});
  auto c = torch::arange(3, torch::kFloat64).view({1, 3, 1});
  auto k = torch::arange(2, torch::kFloat64).view({1, 1, 2});
  auto a = (100 * r + 10 * c + k).contiguous();
  auto v = torch::arange(5, torch::kFloat32);
  for (bool compress : {true, false}) {
    den::write_mat_arrays(path, {{"A", a}, {"v", v}}, compress);
    EXPECT_EQ(den::mat_variable_names(path), (std::vector<std::string>{"A", "v"}));
    auto back = den::read_mat_array(path, "A");
    EXPECT_TRUE(torch::equal(back, a));
    EXPECT_EQ(den::read_mat_array(path, "v").sizes().vec(), (std::vector<int64_t>{1, 5}));
  }
}

TEST(IoMat, ErrorsNameFileAndVariable) {
  TempDir dir;
  const auto path = dir.file("a.mat");
  expect_error_with([&] { den::read_mat_array(path, "A"); }, {path, "no such file"});
  den::write_mat_arrays(path, {{"A", torch::ones({3, 3})}, {"B", torch::ones({2})}});
  expect_error_with([&] { den::read_mat_array(path, "Normal_gt"); }, {path, "'Normal_gt'", "A, B"});
  std::ifstream in(path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto cut = dir.file("cut.mat");
  write_text(cut, bytes.substr(0, bytes.size() - 10));
  expect_error_with([&] { den::read_mat_array(cut, "A"); }, {cut, "truncated"});
  const auto text = dir.file("text.mat");
  write_text(text, std::string(200, 'x'));
  expect_error_with([&] { den::read_mat_array(text, "A"); }, {text, "not a MATLAB"});
}

TEST(IoText, NumericTableParsesAndNamesBadLines) {
  TempDir dir;
  const auto path = dir.file("t.txt");
  write_text(path, "1 2 3\r\n\n 4,5\t6 \n");
  auto t = den::read_numeric_table(path, 3);
  EXPECT_TRUE(torch::equal(t, torch::tensor({1.0, 2.0, 3.0, 4.0, 5.0, 6.0}, torch::kFloat64).view({2, 3})));
  write_text(path, "1 2 3\n4 x 6\n");
  expect_error_with([&] { den::read_numeric_table(path, 3); }, {path, "line 2", "'x'", "3 numbers"});
  write_text(path, "1 2 3\n4 5\n");
  expect_error_with([&] { den::read_numeric_table(path, 3); }, {path, "line 2", "found 2 values"});
  write_text(path, "1 2 3\n4 5 nan\n");
  expect_error_with([&] { den::read_numeric_table(path, 3); }, {path, "line 2", "'nan'"});
  write_text(path, "1 2 3.5e\n");
  expect_error_with([&] { den::read_numeric_table(path, 3); }, {path, "line 1", "'3.5e'"});
  write_text(path, "\n\n");
  expect_error_with([&] { den::read_numeric_table(path, 3); }, {path, "empty"});
  expect_error_with([&] { den::read_numeric_table(dir.file("none.txt"), 3); }, {"none.txt", "missing"});
}

}  // namespace
