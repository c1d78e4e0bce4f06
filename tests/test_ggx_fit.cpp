// The GGX summary of tabulated NDFs for glTF export (den/export/ggx_fit.h): alpha of GGX tables recovered, a
// stated error for lobes GGX cannot match, the metallic rule and the blended textures.
#include <gtest/gtest.h>

#include <den/brdf/ndf_table.h>
#include <den/export/ggx_fit.h>

#include "test_support.h"

#include <cmath>
#include <cstdio>

namespace {

torch::Tensor ggx_table(int64_t n_s, double alpha, double scale = 1.0) {
  return scale * den::ggx_ndf(den::ndf_sample_angles(n_s), alpha);
}

}  // namespace

TEST(GgxFit, TablesMatchGgxNdf) {
  auto alpha = torch::tensor({0.01, 0.3, 1.0}, torch::kFloat64);
  auto G = den::ggx_tables(90, alpha);
  for (int i = 0; i < 3; ++i)
    EXPECT_TRUE(torch::allclose(G[i], ggx_table(90, alpha[i].item<double>()), 1e-12, 0.0));
}

TEST(GgxFit, RecoversAlphaOfGgxTables) {
  for (double alpha : {0.05, 0.2, 0.6}) {
    for (double scale : {1.0, 0.3}) {
      auto fit = den::fit_ggx(ggx_table(90, alpha, scale));
      std::printf("  GGX alpha %.2f scale %.1f: fitted alpha %.6f (rel. %.2e), error %.2e, k_s %.5f, amplitude %.5f\n",
                  alpha, scale, fit.alpha, std::abs(fit.alpha / alpha - 1), fit.relative_error, fit.scale,
                  fit.amplitude);
      EXPECT_LT(std::abs(fit.alpha / alpha - 1.0), 0.01) << "alpha " << alpha;
      EXPECT_NEAR(fit.roughness, std::sqrt(fit.alpha), 1e-12);
      EXPECT_LT(fit.relative_error, 1e-4);
      EXPECT_NEAR(fit.amplitude, scale, 1e-3 * scale);
      EXPECT_NEAR(fit.scale, scale, 0.02 * scale);  // the table's quadrature of a normalised lobe
    }
  }
  // float32 tables fit as well.
  auto fit = den::fit_ggx(ggx_table(90, 0.2).to(torch::kFloat32));
  EXPECT_LT(std::abs(fit.alpha / 0.2 - 1.0), 0.01);
}

TEST(GgxFit, ReportsLargerErrorForNonGgxLobes) {
  auto theta = den::ndf_sample_angles(90);
  auto beckmann = den::beckmann_ndf(theta, 0.2);
  auto two_lobes = 0.5 * den::ggx_ndf(theta, 0.05) + 0.5 * den::ggx_ndf(theta, 0.5);
  auto fb = den::fit_ggx(beckmann);
  auto f2 = den::fit_ggx(two_lobes);
  std::printf("  Beckmann 0.2: GGX alpha %.4f, error %.4f; two GGX lobes (0.05, 0.5): alpha %.4f, error %.4f\n",
              fb.alpha, fb.relative_error, f2.alpha, f2.relative_error);
  // Measured: Beckmann 0.2 -> alpha 0.208, error 0.159; the two lobes -> alpha 0.052, error 0.101 (a GGX
  // table's error is below 1e-7).
  EXPECT_GT(fb.relative_error, 0.05);
  EXPECT_GT(f2.relative_error, 0.05);
  EXPECT_LE(fb.relative_error, 1.0);
  EXPECT_LE(f2.relative_error, 1.0);
}

TEST(GgxFit, ZeroTableAndBounds) {
  auto zero = den::fit_ggx(torch::zeros({90}, torch::kFloat64));
  EXPECT_EQ(zero.scale, 0.0);
  EXPECT_EQ(zero.relative_error, 0.0);
  EXPECT_EQ(zero.alpha, 1.0);
  // A lobe sharper than the range ends at alpha_min.
  auto sharp = den::fit_ggx(ggx_table(90, 0.001));
  EXPECT_NEAR(sharp.alpha, 0.005, 1e-9);
}

TEST(GgxFit, RefusesBadTables) {
  auto t = ggx_table(90, 0.2);
  auto nan = t.clone();
  nan[3] = std::nan("");
  den::test::expect_error_with([&] { den::fit_ggx(nan); }, {"ndf_table", "NaN"});
  den::test::expect_error_with([&] { den::fit_ggx(-t); }, {"ndf_table", "negative"});
  den::test::expect_error_with([&] { den::fit_ggx(t.reshape({9, 10})); }, {"ndf_table", "[n_s]"});
}

TEST(GgxFit, MetallicRule) {
  auto grey = [](double v) { return torch::full({3}, v, torch::kFloat32); };
  EXPECT_EQ(den::derive_metallic(grey(0.5), grey(0.04)), 0.0);  // a dielectric
  EXPECT_EQ(den::derive_metallic(grey(0.5), grey(0.01)), 0.0);
  EXPECT_DOUBLE_EQ(den::derive_metallic(grey(0.0), grey(0.9)), 1.0);  // a metal
  EXPECT_NEAR(den::derive_metallic(grey(0.2), grey(0.24)), 0.5, 1e-6);
  auto gold = torch::tensor({1.0f, 0.78f, 0.34f});
  EXPECT_GT(den::derive_metallic(grey(0.02), gold), 0.9);
  // Base colour: kd for a dielectric, the specular colour for a metal.
  EXPECT_TRUE(torch::allclose(den::derive_base_color(grey(0.3), grey(0.04), 0.0), grey(0.3)));
  EXPECT_TRUE(torch::allclose(den::derive_base_color(grey(0.0), gold, 1.0), gold));
  den::test::expect_error_with([&] { den::derive_metallic(torch::zeros({2}), grey(0.1)); }, {"kd", "C = 1 or 3"});
}

TEST(GgxFit, BasisMaterialsAndTextures) {
  const int64_t n_s = 90;
  // Basis 0: a grey dielectric (GGX 0.3, k_s 1, F0 0.04); basis 1: a metal (GGX 0.05, k_s 20, no diffuse).
  auto B = torch::zeros({n_s + 1, 2, 3}, torch::kFloat64);
  B.narrow(0, 0, n_s).select(1, 0).copy_(ggx_table(n_s, 0.3).unsqueeze(1).expand({n_s, 3}));
  B.narrow(0, 0, n_s).select(1, 1).copy_(ggx_table(n_s, 0.05, 20.0).unsqueeze(1).expand({n_s, 3}));
  B[n_s][0] = 0.5;
  auto bases = den::basis_materials(B, torch::full({2}, 0.04, torch::kFloat64));
  ASSERT_EQ(bases.size(), 2u);
  EXPECT_NEAR(bases[0].fit.roughness, std::sqrt(0.3), 1e-3);
  EXPECT_NEAR(bases[1].fit.roughness, std::sqrt(0.05), 1e-3);
  EXPECT_LT(bases[0].metallic, 0.01);
  EXPECT_GT(bases[1].metallic, 0.99);
  EXPECT_NEAR(bases[0].base_color[0].item<float>(), 0.5f, 1e-2);
  // Weights: left column basis 0, right column basis 1, one empty texel.
  auto z = torch::zeros({2, 2, 2});
  z.select(1, 0).select(1, 0).fill_(1.0);
  z.select(1, 1).select(1, 1).fill_(1.0);
  z[1][1].zero_();
  auto tex = den::material_textures(bases, z);
  ASSERT_EQ(tex.base_color.sizes(), (std::vector<int64_t>{2, 2, 3}));
  EXPECT_NEAR(tex.metallic_roughness[0][0][1].item<float>(), bases[0].fit.roughness, 1e-6);
  EXPECT_NEAR(tex.metallic_roughness[0][1][2].item<float>(), bases[1].metallic, 1e-6);
  EXPECT_NEAR(tex.metallic_roughness[1][1][1].item<float>(),
              0.5 * (bases[0].fit.roughness + bases[1].fit.roughness), 1e-6);
  EXPECT_EQ(tex.metallic_roughness.select(2, 0).abs().max().item<float>(), 0.0f);
  // Weights free in scale (den's refined weights may be): a texel at 0.6 of basis 0 has 0.6 of its colour and
  // its roughness; one at 0.3 + 0.3 the mean roughness, not 0.6 of it.
  auto zs = z.clone();
  zs[0][0][0] = 0.6;
  zs[1][1][0] = 0.3;
  zs[1][1][1] = 0.3;
  auto scaled = den::material_textures(bases, zs);
  EXPECT_NEAR(scaled.base_color[0][0][0].item<float>(), 0.6f * tex.base_color[0][0][0].item<float>(), 1e-6);
  EXPECT_NEAR(scaled.metallic_roughness[0][0][1].item<float>(), bases[0].fit.roughness, 1e-6);
  EXPECT_NEAR(scaled.metallic_roughness[1][1][1].item<float>(),
              0.5 * (bases[0].fit.roughness + bases[1].fit.roughness), 1e-6);
  den::test::expect_error_with([&] { den::material_textures(bases, torch::zeros({2, 2, 3})); },
                               {"weights", "n_c = 2"});
}
