// The true materials rendered on a capture's observations (train/app/truth_render.h): the directions it rebuilds
// from the cosines give back the BRDF at the directions the cosines were made from.
#include "test_support.h"

#include <den/data/geometry.h>
#include <den/synth/materials.h>
#include <den/train/app/truth_render.h>
#include <den/util/tensor_options.h>

namespace {

using den::kF64;

torch::Tensor upper_hemisphere(int64_t n) {
  auto v = torch::randn({n, 3}, kF64);
  v.select(1, 2).abs_().add_(0.05);
  return v / v.norm(2, 1, true);
}

// n_p points, one observation each, under two analytic materials blended by `w` [n_p, 2].
den::Capture blended_capture(const torch::Tensor& wi, const torch::Tensor& wo, const torch::Tensor& w,
                             bool colocated) {
  const int64_t n_p = wi.size(0);
  den::Capture c;
  c.source = "test";
  auto n = torch::tensor({0.0, 0.0, 1.0}, kF64).expand({n_p, 3});
  c.obs.P = colocated ? wi.select(1, 2).reshape({n_p, 1, 1}).contiguous()
                      : den::cosines_from_directions(n, wi, wo).unsqueeze(1).contiguous();
  c.obs.I = torch::full({n_p, 1, 3}, 0.1, kF64);
  c.obs.L = torch::tensor({2.0, 1.0, 0.5}, kF64).expand({n_p, 1, 3}).contiguous();
  c.obs.M = torch::ones({n_p, 1}, torch::kBool);
  c.brdf = den::BrdfOptions().colocated(colocated).fresnel(!colocated);
  c.material_specs = {"ggx:alpha=0.3:kd=0.5/0.2/0.1:ks=1:f0=0.04", "gold-metal"};
  c.material_weights = w;
  return c;
}

TEST(TruthRender, RebuiltDirectionsGiveTheBrdfAtTheOriginalOnes) {
  torch::manual_seed(3);
  const int64_t n_p = 400;
  auto wi = upper_hemisphere(n_p), wo = upper_hemisphere(n_p);
  auto w0 = torch::rand({n_p, 1}, kF64);
  auto w = torch::cat({w0, 1 - w0}, 1);
  const auto c = blended_capture(wi, wo, w, false);
  auto prep = den::prepare(c.obs, c.brdf, "test");
  auto rendered = den::render_ground_truth(c, prep).squeeze(1);
  // Expected: the materials at the original directions (any azimuth: the lobes are isotropic), times
  // L (i.n), computed here without the cosines.
  auto a = den::SynthMaterial::parse(c.material_specs[0]), b = den::SynthMaterial::parse(c.material_specs[1]);
  auto f = a.eval(wi, wo) * w.select(1, 0).unsqueeze(1) + b.eval(wi, wo) * w.select(1, 1).unsqueeze(1);
  auto expected = f * c.obs.L.squeeze(1) * wi.select(1, 2).unsqueeze(1);
  EXPECT_LT(((rendered - expected).abs() / expected.abs().clamp_min(1e-9)).max().item<double>(), 1e-9);
}

TEST(TruthRender, ColocatedObservationsRenderAtEqualDirections) {
  torch::manual_seed(4);
  const int64_t n_p = 200;
  auto wi = upper_hemisphere(n_p);
  auto w = torch::cat({torch::ones({n_p, 1}, kF64), torch::zeros({n_p, 1}, kF64)}, 1);
  const auto c = blended_capture(wi, wi, w, true);
  auto prep = den::prepare(c.obs, c.brdf, "test");
  auto rendered = den::render_ground_truth(c, prep).squeeze(1);
  auto f = den::SynthMaterial::parse(c.material_specs[0]).eval(wi, wi);
  auto expected = f * c.obs.L.squeeze(1) * wi.select(1, 2).unsqueeze(1);
  EXPECT_LT(((rendered - expected).abs() / expected.abs().clamp_min(1e-9)).max().item<double>(), 1e-9);
  // Masked observations render 0.
  auto masked = c;
  masked.obs.M = torch::zeros_like(c.obs.M);
  masked.obs.M.slice(0, 0, 10).fill_(true);
  auto r2 = den::render_ground_truth(masked, den::prepare(masked.obs, masked.brdf, "test")).squeeze(1);
  EXPECT_EQ(r2.slice(0, 10).abs().max().item<double>(), 0.0);
  EXPECT_GT(r2.slice(0, 0, 10).abs().min().item<double>(), 0.0);
}

TEST(TruthRender, CaptureWithoutGroundTruthIsAnError) {
  auto wi = upper_hemisphere(4);
  auto c = blended_capture(wi, wi, torch::ones({4, 2}, kF64) / 2, true);
  c.material_specs.clear();
  den::test::expect_error_with([&] { den::render_ground_truth(c, den::prepare(c.obs, c.brdf, "test")); },
                               {"test", "no material ground truth"});
}

}  // namespace
