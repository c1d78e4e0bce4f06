// Environment maps for relighting (den/render/environment_map.h, den/io/rgbe.h) and the MIS estimator under them
// (den/render/environment_shading.h): the sampler's pdf, the lat-long convention, the white furnace and the
// 1 / sqrt(spp) convergence, and bad maps named by file.
#include "test_support.h"

#include <ATen/CPUGeneratorImpl.h>
#include <den/io/exr.h>
#include <den/io/rgbe.h>
#include <den/brdf/ndf_table.h>
#include <den/model/tabulated_svbrdf.h>
#include <den/render/environment_map.h>
#include <den/render/tabulated_surface.h>
#include <den/util/tensor_options.h>

#include <filesystem>
#include <fstream>

namespace {

using den::test::TempDir;
using den::kF64;
const std::string kEnvmaps = std::string(DEN_SHARED_DIR) + "/data/envmaps";

// A 32 x 64 map: a sky gradient plus a small, 2000-times brighter sun.
den::EnvironmentMap sunny_map() {
  auto rgb = torch::zeros({32, 64, 3}, kF64);
  auto rows = torch::linspace(1.0, 0.1, 32, kF64).view({32, 1, 1});
  rgb += rows * torch::tensor({0.5, 0.7, 1.0}, kF64).view({1, 1, 3});
  rgb.slice(0, 8, 10).slice(1, 20, 22) += 2000.0;
  return den::EnvironmentMap(rgb, "sunny");
}

torch::Tensor random_unit(int64_t k, uint64_t seed) {
  auto gen = at::detail::createCPUGenerator(seed);
  auto v = torch::randn({k, 3}, gen, kF64);
  return v / v.norm(2, 1, true);
}

TEST(EnvironmentMap, PdfIntegratesToOneAndAgreesWithTheSampler) {
  const auto map = sunny_map();
  // Quadrature of the pdf over the sphere.
  const int64_t nt = 1024, np = 2048;
  auto t = (torch::arange(nt, kF64) + 0.5) * (M_PI / nt), p = (torch::arange(np, kF64) + 0.5) * (2 * M_PI / np);
  auto g = torch::meshgrid({t, p}, "ij");
  auto st = torch::sin(g[0]);
  auto d = torch::stack({st * torch::sin(g[1]), torch::cos(g[0]), st * torch::cos(g[1])}, 2).view({-1, 3});
  const double integral =
      (map.pdf(d) * st.view({-1})).sum().item<double>() * (M_PI / nt) * (2 * M_PI / np);
  EXPECT_NEAR(integral, 1.0, 1e-3);
  // The sampler's pdf is pdf() at its directions; the sun draws its share of the samples.
  auto s = map.sample(torch::rand({200000, 2}, kF64));
  EXPECT_LT(((s.pdf - map.pdf(s.directions)).abs() / s.pdf).max().item<double>(), 1e-6);
  EXPECT_TRUE(torch::allclose(s.radiance, map.eval(s.directions)));
  auto sun = (s.radiance.select(1, 0) > 1000).to(torch::kFloat64).mean().item<double>();
  // Expected share: the sun's luminance-times-solid-angle weight over the map's.
  auto lum = map.radiance().select(2, 0) * 0.2126 + map.radiance().select(2, 1) * 0.7152 +
             map.radiance().select(2, 2) * 0.0722;
  auto w = lum * torch::sin((torch::arange(32, kF64) + 0.5) * (M_PI / 32)).unsqueeze(1);
  const double share = (w.slice(0, 8, 10).slice(1, 20, 22).sum() / w.sum()).item<double>();
  EXPECT_NEAR(sun, share, 4 * std::sqrt(share * (1 - share) / 200000));
}

TEST(EnvironmentMap, LatLongConventionIsAsDocumented) {
  auto rgb = torch::zeros({4, 8, 3}, kF64);
  rgb[0][3][0] = 1.0;  // zenith row
  rgb[2][0][1] = 1.0;  // just below the horizon, phi in [0, pi/4): around +z
  rgb[1][4][2] = 1.0;  // above the horizon, phi in [pi, 5pi/4): around -z
  den::EnvironmentMap map(rgb, "convention");
  auto at = [&](double x, double y, double z) {
    auto d = torch::tensor({{x, y, z}}, kF64);
    return map.eval(d / d.norm(2, 1, true))[0];
  };
  const double phi0 = M_PI / 8, phi4 = M_PI + M_PI / 8;  // the centres of columns 0 and 4
  const double top = M_PI / 8, phi3 = 7 * M_PI / 8;  // the centre of row 0 and of column 3
  EXPECT_EQ(at(std::sin(top) * std::sin(phi3), std::cos(top), std::sin(top) * std::cos(phi3))[0].item<double>(), 1.0);
  const double below = 5 * M_PI / 8, above = 3 * M_PI / 8;  // row centres of rows 2 and 1
  EXPECT_EQ(at(std::sin(below) * std::sin(phi0), std::cos(below), std::sin(below) * std::cos(phi0))[1].item<double>(), 1.0);
  EXPECT_EQ(at(std::sin(above) * std::sin(phi4), std::cos(above), std::sin(above) * std::cos(phi4))[2].item<double>(), 1.0);
}

TEST(EnvironmentMap, BadMapsNameTheFileAndWhatWasExpected) {
  TempDir dir;
  den::write_exr(dir.file("square.exr"), torch::ones({16, 16, 3}), {"R", "G", "B"});
  den::test::expect_error_with([&] { den::EnvironmentMap::read(dir.file("square.exr")); },
                               {"square.exr", "lat-long", "width = 2 x height", "16 x 16"});
  auto nan = torch::ones({8, 16, 3});
  nan[2][3][1] = std::nanf("");
  den::write_exr(dir.file("nan.exr"), nan, {"R", "G", "B"});
  den::test::expect_error_with([&] { den::EnvironmentMap::read(dir.file("nan.exr")); }, {"nan.exr", "NaN or Inf"});
  auto neg = torch::ones({8, 16, 3});
  neg[1][1][0] = -0.5f;
  den::write_exr(dir.file("neg.exr"), neg, {"R", "G", "B"});
  den::test::expect_error_with([&] { den::EnvironmentMap::read(dir.file("neg.exr")); }, {"neg.exr", "negative"});
  den::test::expect_error_with([&] { den::EnvironmentMap::read(dir.file("missing.hdr")); },
                               {"missing.hdr", "cannot open"});
  den::test::write_text(dir.file("text.hdr"), "hello\n");
  den::test::expect_error_with([&] { den::EnvironmentMap::read(dir.file("text.hdr")); },
                               {"text.hdr", "#?RADIANCE"});
  den::test::expect_error_with([&] { den::EnvironmentMap::read(dir.file("map.png")); }, {"map.png", ".exr", ".hdr"});
}

// A .hdr written byte by byte: one flat scanline (width 4 is below RLE's minimum of 8) or RLE scanlines.
void write_hdr(const std::string& path, int64_t H, int64_t W, const std::vector<uint8_t>& pixels) {
  std::ofstream out(path, std::ios::binary);
  out << "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y " << H << " +X " << W << "\n";
  out.write(reinterpret_cast<const char*>(pixels.data()), static_cast<std::streamsize>(pixels.size()));
}

TEST(Rgbe, FlatAndRunLengthScanlinesDecode) {
  TempDir dir;
  // Flat: (128, 64, 32, e = 129) is (128.5, 64.5, 32.5) / 256 * 2 = 1.00390625, 0.50390625, 0.25390625.
  write_hdr(dir.file("flat.hdr"), 1, 4, {128, 64, 32, 129, 0, 0, 0, 0, 255, 255, 255, 128, 1, 2, 3, 130});
  auto flat = den::read_rgbe(dir.file("flat.hdr"));
  ASSERT_EQ(flat.sizes(), (std::vector<int64_t>{1, 4, 3}));
  EXPECT_NEAR(flat[0][0][0].item<float>(), 128.5f / 128, 1e-6);
  EXPECT_NEAR(flat[0][0][2].item<float>(), 32.5f / 128, 1e-6);
  EXPECT_EQ(flat[0][1].abs().sum().item<float>(), 0.0f);  // e = 0 is black
  EXPECT_NEAR(flat[0][2][1].item<float>(), 255.5f / 256, 1e-6);
  // RLE, width 8: per channel a run of 8 (128 + 8, value) except green, given as 8 literals.
  std::vector<uint8_t> rle = {2, 2, 0, 8, 136, 100, 8, 0, 1, 2, 3, 4, 5, 6, 7, 136, 50, 136, 129};
  write_hdr(dir.file("rle.hdr"), 1, 8, rle);
  auto r = den::read_rgbe(dir.file("rle.hdr"));
  for (int x = 0; x < 8; ++x) {
    EXPECT_NEAR(r[0][x][0].item<float>(), 100.5f / 128, 1e-6) << x;
    EXPECT_NEAR(r[0][x][1].item<float>(), (x + 0.5f) / 128, 1e-6) << x;
    EXPECT_NEAR(r[0][x][2].item<float>(), 50.5f / 128, 1e-6) << x;
  }
  rle.resize(rle.size() - 3);
  write_hdr(dir.file("short.hdr"), 1, 8, rle);
  den::test::expect_error_with([&] { den::read_rgbe(dir.file("short.hdr")); }, {"short.hdr", "truncated"});
}

TEST(Rgbe, SharedMapMatchesItsExrTwin) {
  const std::string hdr = kEnvmaps + "/venice_sunset_1k.hdr", exr = kEnvmaps + "/venice_sunset_1k.exr";
  if (!std::filesystem::exists(hdr) || !std::filesystem::exists(exr))
    GTEST_SKIP() << "shared data not found at " << kEnvmaps << " (../shared is absent): skipping";
  const auto a = den::EnvironmentMap::read(hdr), b = den::EnvironmentMap::read(exr);
  ASSERT_EQ(a.radiance().sizes(), b.radiance().sizes());
  // RGBE keeps 8 bits of mantissa (0.4 % steps at worst, finer for the brightest channel); the EXR is a
  // conversion of the same map.
  auto rel = (a.radiance() - b.radiance()).abs() / b.radiance().abs().clamp_min(1e-3);
  EXPECT_LT(rel.median().item<double>(), 0.01) << rel.median();
  EXPECT_NEAR(a.radiance().mean().item<double>() / b.radiance().mean().item<double>(), 1.0, 0.01);
}

TEST(EnvironmentShading, WhiteFurnaceRadiatesTheConstant) {
  // A white Lambertian under a constant unit environment radiates 1 in every direction, at every normal: the
  // estimate over a sphere's worth of normals averages to 1, and every point's reaches 1 as spp grows.
  const auto map = den::EnvironmentMap::constant({1.0, 1.0, 1.0});
  auto n = random_unit(2000, 1), wo = random_unit(2000, 2);
  wo = torch::where(((wo * n).sum(1, true) < 0), -wo, wo);
  for (int64_t spp : {64, 1024}) {
    auto L = den::shade_environment(map, den::lambertian_brdf({1, 1, 1}), n, wo,
                                    den::EnvironmentShadingOptions().spp(spp).seed(3));
    const double mean = L.mean().item<double>(), rms = (L - 1).pow(2).mean().sqrt().item<double>();
    const double worst = (L - 1).abs().max().item<double>();
    std::cout << "furnace spp " << spp << ": mean " << mean << ", per-point RMS error " << rms << ", worst " << worst
              << "\n";
    // Measured: mean 0.99992 / 1.00035, per-point RMS 0.062 / 0.016 (half of the map's uniform
    // samples fall below a point's horizon, so MIS is not zero-variance here as pure cosine sampling would be).
    EXPECT_NEAR(mean, 1.0, 0.002) << spp;
    EXPECT_LT(rms, spp == 64 ? 0.08 : 0.02) << spp;
  }
}

TEST(EnvironmentShading, ErrorFallsAsOneOverSqrtSpp) {
  const auto map = sunny_map();
  auto n = random_unit(300, 4), wo = n.clone();
  auto reference = den::environment_reference(map, den::lambertian_brdf({0.8, 0.8, 0.8}), n, wo, 4);
  std::vector<double> log_spp, log_err;
  for (int64_t spp : {4, 16, 64, 256}) {
    auto L = den::shade_environment(map, den::lambertian_brdf({0.8, 0.8, 0.8}), n, wo,
                                    den::EnvironmentShadingOptions().spp(spp).seed(5));
    const double rms = ((L - reference) / reference).pow(2).mean().sqrt().item<double>();
    log_spp.push_back(std::log(static_cast<double>(spp)));
    log_err.push_back(std::log(rms));
    std::cout << "spp " << spp << ": relative RMS error " << rms << "\n";
  }
  // Least-squares slope of log error against log spp: -0.5 for an unbiased estimator of finite variance.
  double mx = 0, my = 0;
  for (size_t i = 0; i < log_spp.size(); ++i) mx += log_spp[i] / 4, my += log_err[i] / 4;
  double sxy = 0, sxx = 0;
  for (size_t i = 0; i < log_spp.size(); ++i) sxy += (log_spp[i] - mx) * (log_err[i] - my), sxx += std::pow(log_spp[i] - mx, 2);
  EXPECT_NEAR(sxy / sxx, -0.5, 0.08);
}

}  // namespace

namespace {

TEST(EnvironmentShading, TabulatedLobeMatchesBruteForceQuadrature) {
  // One basis of den's model (a GGX table, alpha 0.3, k_d 0.2, F0 0.04, shadowing and Fresnel on) under the sunny
  // map, at a few (n, o): the MIS estimate against the midpoint rule over the map's pixels (8 x 8 per pixel).
  const int64_t n_s = 90;
  auto ndf = den::tabulate_ndf(n_s, [](const torch::Tensor& t) { return den::ggx_ndf(t, 0.3); });  // [n_s]
  auto B = torch::zeros({n_s + 1, 1, 3}, kF64);
  B.narrow(0, 0, n_s).copy_(ndf.view({n_s, 1, 1}).expand({n_s, 1, 3}));
  B[n_s] = torch::tensor({{0.2, 0.2, 0.2}}, kF64);
  const den::TabulatedSvbrdf model(B, 0.04, den::BrdfOptions());
  const auto f = den::tabulated_brdf(model, torch::ones({4, 1}, kF64));
  const auto map = sunny_map();
  auto n = torch::tensor({{0.0, 1.0, 0.0}, {0.6, 0.8, 0.0}, {0.0, 0.6, 0.8}, {-0.48, 0.6, 0.64}}, kF64);
  auto wo = torch::tensor({{0.0, 0.8, 0.6}, {0.0, 1.0, 0.0}, {0.6, 0.8, 0.0}, {0.0, 0.0, 1.0}}, kF64);
  wo = wo / wo.norm(2, 1, true);
  auto reference = den::environment_reference(map, f, n, wo, 8);
  auto estimate = den::shade_environment(map, f, n, wo, den::EnvironmentShadingOptions().spp(65536).seed(9));
  auto rel = ((estimate - reference) / reference).abs();
  std::cout << "tabulated lobe: reference " << reference.select(1, 0) << " relative error " << rel.select(1, 0) << "\n";
  EXPECT_LT(rel.max().item<double>(), 0.01);  // measured: 0.16 % to 0.33 %
  EXPECT_GT(reference.min().item<double>(), 0.0);
}

}  // namespace
