// Importance sampling of a fitted model's lobes (den/render/lobe_sampling.h): the density is a density, it is
// the sampler's, and as the environment estimator's second strategy it lowers the error of a glossy lobe under a
// wide map against cosine sampling at the same spp, without bias.
#include "test_support.h"

#include <den/brdf/ndf_table.h>
#include <den/render/environment_shading.h>
#include <den/render/lobe_sampling.h>
#include <den/render/tabulated_surface.h>
#include <den/util/tensor_options.h>

#include <ATen/CPUGeneratorImpl.h>

#include <cmath>

namespace {

using den::kF64;

/// Two bases: a sharp GGX lobe (alpha 0.05, grey, little diffuse) and a rough one (alpha 0.4, reddish diffuse).
den::TabulatedSvbrdf glossy_model() {
  const den::BrdfOptions options;
  const int64_t n_s = options.n_s();
  auto B = torch::zeros({n_s + 1, 2, 3}, kF64);
  auto sharp = den::tabulate_ndf(n_s, [](const torch::Tensor& t) { return den::ggx_ndf(t, 0.05); });
  auto rough = den::tabulate_ndf(n_s, [](const torch::Tensor& t) { return den::ggx_ndf(t, 0.4); });
  B.select(1, 0).narrow(0, 0, n_s).copy_(sharp.unsqueeze(1).expand({-1, 3}) * 0.8);
  B.select(1, 1).narrow(0, 0, n_s).copy_(rough.unsqueeze(1).expand({-1, 3}) * 0.3);
  B.select(0, n_s).copy_(torch::tensor({{0.05, 0.05, 0.05}, {0.5, 0.2, 0.1}}, kF64));
  return den::TabulatedSvbrdf(B, 0.04, options);
}

torch::Tensor unit(torch::Tensor v) { return v / v.norm(2, 1, true); }

TEST(LobeSampling, DensityIntegratesToOneAndIsTheSamplersOwn) {
  const auto model = glossy_model();
  const den::TabulatedLobeSampler sampler(model);
  auto n = unit(torch::tensor({{0.2, 0.1, 1.0}}, kF64));
  auto wo = unit(torch::tensor({{-0.5, 0.3, 0.8}}, kF64));
  auto z = torch::tensor({{0.6, 0.4}}, kF64);
  // The density over the sphere by a midpoint rule, fine enough for the sharp lobe (alpha 0.05).
  const int64_t H = 1500, W = 3000;
  auto theta = (torch::arange(H, kF64) + 0.5) * (M_PI / H), phi = (torch::arange(W, kF64) + 0.5) * (2 * M_PI / W);
  double integral = 0;
  for (int64_t r = 0; r < H; ++r) {
    const double t = theta[r].item<double>();
    auto d = torch::stack({std::sin(t) * torch::cos(phi), std::sin(t) * torch::sin(phi), torch::full_like(phi, std::cos(t))}, 1);
    auto p = sampler.pdf(z.expand({W, 2}), d, wo.expand({W, 3}), n.expand({W, 3}));
    integral += p.sum().item<double>() * std::sin(t) * (M_PI / H) * (2 * M_PI / W);
  }
  EXPECT_NEAR(integral, 1.0, 0.01);
  // The sampler draws from that density: E[g / pdf] = integral of g, for g = (i.n)^+ (whose integral is pi).
  auto gen = at::detail::createCPUGenerator(5);
  const int64_t k = 200000;
  auto wi = sampler.sample(z.expand({k, 2}), wo.expand({k, 3}), n.expand({k, 3}), torch::rand({k, 3}, gen, kF64));
  auto p = sampler.pdf(z.expand({k, 2}), wi, wo.expand({k, 3}), n.expand({k, 3}));
  auto g = (wi * n).sum(1).clamp_min(0.0);
  auto ratio = torch::where(p > 0, g / p.clamp_min(1e-300), torch::zeros_like(g));
  EXPECT_NEAR(ratio.mean().item<double>() / M_PI, 1.0, 0.01);
  EXPECT_TRUE(((g <= 0) | (p > 0)).all().item<bool>());  // every direction that can contribute has density
}

TEST(LobeSampling, GlossyLobeUnderAWideMapConvergesFasterThanCosineSampling) {
  // A sky: bright and smooth over the upper half, dim below, with a warm band: wide, so map sampling alone spreads
  // its samples over the whole sky while the sharp lobe reflects a small part of it.
  const int64_t H = 32;
  auto rows = (torch::arange(H, kF64) + 0.5) / H;
  auto radiance = torch::zeros({H, 2 * H, 3}, kF64);
  for (int64_t r = 0; r < H; ++r) {
    const double v = rows[r].item<double>();
    radiance[r].copy_(torch::tensor({v < 0.5 ? 2.0 - v : 0.1, v < 0.5 ? 1.5 : 0.1, v < 0.5 ? 1.0 + v : 0.1}, kF64));
  }
  radiance.slice(1, 10, 14).mul_(3.0);
  const den::EnvironmentMap map(radiance, "sky");
  const auto model = glossy_model();
  auto gen = at::detail::createCPUGenerator(11);
  const int64_t k = 24;
  auto n = unit(torch::randn({k, 3}, gen, kF64) * 0.3 + torch::tensor({0.0, 1.0, 0.0}, kF64));
  auto wo = unit(n + 0.6 * torch::randn({k, 3}, gen, kF64));
  wo = torch::where(((wo * n).sum(1, true) > 0.2), wo, n);
  auto z = torch::tensor({0.9, 0.1}, kF64).repeat({k, 1});
  const auto f = den::tabulated_brdf(model, z);
  const auto sampling = den::tabulated_sampling(model, z);
  const auto reference = den::environment_reference(map, f, n, wo, 8);
  auto rel_rms = [&](const den::BrdfSampling& s, int64_t spp, uint64_t seed) {
    auto L = den::shade_environment(map, f, n, wo, den::EnvironmentShadingOptions().spp(spp).seed(seed), {}, s);
    return ((L - reference) / reference.clamp_min(1e-9)).square().mean().sqrt().item<double>();
  };
  const double cosine = rel_rms({}, 64, 1), lobe = rel_rms(sampling, 64, 1);
  std::printf("  64 spp: relative RMS error %.4f with cosine sampling, %.4f with lobe sampling (%.1fx)\n", cosine, lobe,
              cosine / lobe);
  EXPECT_LT(lobe, 0.5 * cosine);
  const double converged = rel_rms(sampling, 16384, 2);
  std::printf("  16384 spp with lobe sampling: %.4f\n", converged);
  EXPECT_LT(converged, 0.01);  // unbiased: it converges to the quadrature
}

}  // namespace
