// Display-referred pictures (den/io/display.h) and den fit's images/: the sRGB curve, the exposure rule, the
// contact sheet, and PNGs that show a dark capture at a visible brightness while the EXRs stay linear.
#include "test_support.h"

#include <den/io/display.h>
#include <den/io/exr.h>
#include <den/io/png.h>
#include <den/train/app/run.h>
#include <den/util/tensor_options.h>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>

namespace {

using den::kF64;

TEST(Display, SrgbCurveHitsTheStandardsValues) {
  auto v = torch::tensor({0.0, 0.0031308, 0.18, 0.5, 1.0}, kF64);
  auto e = den::linear_to_srgb(v);
  // IEC 61966-2-1: the linear segment meets the power segment at 0.0031308 -> 0.040450; mid grey 0.18 ->
  // 0.461356; 0.5 -> 0.735357.
  const double expected[] = {0.0, 0.0404500, 0.4613561, 0.7353570, 1.0};
  for (int i = 0; i < 5; ++i) EXPECT_NEAR(e[i].item<double>(), expected[i], 2e-6) << i;
  auto x = torch::rand({1000}, kF64);
  EXPECT_LT((den::srgb_to_linear(den::linear_to_srgb(x)) - x).abs().max().item<double>(), 1e-12);
  // Out-of-range values clamp to black and white.
  auto clamped = den::linear_to_srgb(torch::tensor({-0.5, 3.0}, kF64));
  EXPECT_EQ(clamped[0].item<double>(), 0.0);
  EXPECT_NEAR(clamped[1].item<double>(), 1.0, 1e-12);
}

TEST(Display, ExposureMapsThePercentileOfTheSetToWhite) {
  // Two dark images, brightness uniform in (0, 0.05], and zero background: the exposure is 1 / the 99.5th
  // percentile of the lit pixels' brightest channel, over both images together.
  auto a = torch::zeros({100, 100, 3}, kF64), b = torch::zeros({100, 100, 3}, kF64);
  a.slice(0, 0, 50).select(2, 1).copy_(torch::linspace(1e-4, 0.05, 5000, kF64).view({50, 100}));
  b.slice(0, 50, 100).select(2, 0).copy_(torch::linspace(1e-4, 0.05, 5000, kF64).view({50, 100}));
  const double k = den::display_exposure({a, b});
  const double p = torch::quantile(torch::cat({torch::linspace(1e-4, 0.05, 5000, kF64),
                                               torch::linspace(1e-4, 0.05, 5000, kF64)}),
                                   den::kDisplayPercentile / 100).item<double>();
  EXPECT_NEAR(k, 1.0 / p, 1e-9 / p);
  EXPECT_GT(k, 19.0);  // about 1 / 0.04975
  EXPECT_EQ(den::display_exposure({torch::zeros({4, 4, 3})}), 1.0);
  auto shown = den::to_display(a, k);
  EXPECT_NEAR(shown.max().item<double>(), 1.0, 1e-6);
  EXPECT_THROW(den::to_display(a, 0.0), c10::Error);
}

TEST(Display, ContactSheetPlacesTilesOnAGrid) {
  std::vector<std::vector<torch::Tensor>> rows;
  for (int r = 0; r < 2; ++r) {
    rows.emplace_back();
    for (int c = 0; c < 3; ++c) rows.back().push_back(torch::full({5, 7, 3}, 0.1 * (3 * r + c)));
  }
  auto sheet = den::contact_sheet(rows, 2, 1.0);
  ASSERT_EQ(sheet.sizes(), (std::vector<int64_t>{2 * 7 + 2, 3 * 9 + 2, 3}));
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 3; ++c)
      EXPECT_NEAR(sheet[2 + r * 7 + 2][2 + c * 9 + 3][0].item<double>(), 0.1 * (3 * r + c), 1e-6) << r << c;
  EXPECT_EQ(sheet[0][0][0].item<double>(), 1.0);   // the border
  EXPECT_EQ(sheet[8][10][1].item<double>(), 1.0);  // a gap between tiles
  rows[1].pop_back();
  den::test::expect_error_with([&] { den::contact_sheet(rows); }, {"row 1", "2 tiles", "3"});
}

TEST(Display, FitWritesDisplayReferredPngsAndAContactSheet) {
  den::test::TempDir dir;
  const auto out = dir.file("fit");
  den::run_fit(den::RunOptions().n_c(3).out(out).progress(false).trainer(den::TrainerOptions().epochs(1)));
  namespace fs = std::filesystem;
  std::ifstream in(out + "/images/display.json");
  ASSERT_TRUE(in.good());
  const auto display = nlohmann::json::parse(in);
  const double exposure = display.at("exposure").get<double>();
  const auto& names = display.at("contact_sheet").at("rows");
  ASSERT_EQ(names.size(), 3u);
  std::vector<torch::Tensor> linear, shown;
  for (const auto& n : names) {
    const std::string stem = out + "/images/" + n.get<std::string>().substr(0, n.get<std::string>().find_last_of('.'));
    auto exr = den::read_exr(stem + "_photo.exr");
    linear.push_back(torch::stack({exr.channel("R"), exr.channel("G"), exr.channel("B")}, 2));
    shown.push_back(den::read_png(stem + "_photo.png", torch::kFloat64).pixels);
  }
  // The exposure maps the three linear photos' 99.5th percentile of brightness (the largest channel, lit pixels)
  // to white: at most 0.5 % of the lit pixels (and one) exceed 1 / exposure, at least 0.5 % reach 0.99 / exposure.
  std::vector<torch::Tensor> lit;
  for (auto& l : linear) {
    auto b = std::get<0>(l.to(torch::kFloat64).reshape({-1, 3}).max(1));
    lit.push_back(b.masked_select(b > 0));
  }
  const auto brightness = torch::cat(lit) * exposure;
  const double n_lit = static_cast<double>(brightness.numel());
  EXPECT_LE((brightness > 1.0 + 1e-9).sum().item<double>(), 0.005 * n_lit + 1);
  EXPECT_GE((brightness >= 0.99).sum().item<double>(), 0.005 * n_lit - 1);
  EXPECT_GT(exposure, 1.0);
  // Each PNG pixel is srgb(exposure * linear), to 8-bit rounding.
  for (size_t i = 0; i < linear.size(); ++i) {
    auto expected = den::linear_to_srgb(linear[i].to(torch::kFloat64) * exposure);
    EXPECT_LT((shown[i] - expected).abs().max().item<double>(), 0.5 / 255 + 1e-6) << i;
  }
  // The set's 99.5th percentile of brightness shows white: the pictures are not dark.
  std::vector<torch::Tensor> bright;
  for (auto& s : shown) {
    auto b = std::get<0>(s.reshape({-1, 3}).max(1));
    bright.push_back(b.masked_select(b > 0));
  }
  EXPECT_GT(torch::quantile(torch::cat(bright), 0.995).item<double>(), 0.99);
  const auto sheet = den::read_png_info(out + "/contact_sheet.png");
  EXPECT_EQ(sheet.height, 3 * (shown[0].size(0) + 4) + 4);
  EXPECT_EQ(sheet.width, 3 * (shown[0].size(1) + 4) + 4);
}

}  // namespace
