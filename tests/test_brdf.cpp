// Properties of the BRDF maths (docs/design.md 3): shadowing bounds, k_s of normalised lobes, the Lambda bound,
// reciprocity, the kernels against the plain-tensor reference, and float32 against float64.
#include <gtest/gtest.h>

#include <den/brdf/fresnel.h>
#include <den/brdf/microfacet.h>
#include <den/brdf/ndf_table.h>
#include <den/brdf/shadowing.h>
#include <den/data/geometry.h>
#include <den/data/observations.h>
#include <den/modules/detail/basis_kernel.h>
#include <den/modules/detail/kernels.h>
#include <den/modules/distance_measure_function.h>
#include <den/modules/reprojection_function.h>
#include <den/modules/layer_cases.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <string>
#include <vector>

namespace {

// max |a - b| / max |b| (0 when both vanish): the error relative to the scale of the reference b.
double rel_to_max(const torch::Tensor& a, const torch::Tensor& b) {
  auto a64 = a.to(torch::kFloat64), b64 = b.to(torch::kFloat64);
  const double err = (a64 - b64).abs().max().item<double>();
  const double scale = b64.abs().max().item<double>();
  if (scale == 0.0) return err;
  return err / scale;
}

// NDF tables [n_s, K] (float64, columns): Beckmann and GGX lobes, a delta-like table, an all-zero table and
// random positive tables.
struct NamedTables {
  std::vector<std::string> names;
  torch::Tensor D;  // [n_s, K]
};

NamedTables test_tables(int64_t n_s) {
  NamedTables t;
  std::vector<torch::Tensor> cols;
  auto theta = den::ndf_sample_angles(n_s);
  for (double alpha : {0.05, 0.1, 0.2, 0.3, 0.5, 0.8}) {
    cols.push_back(den::beckmann_ndf(theta, alpha));
    t.names.push_back("beckmann " + std::to_string(alpha));
    cols.push_back(den::ggx_ndf(theta, alpha));
    t.names.push_back("ggx " + std::to_string(alpha));
  }
  auto delta = torch::zeros({n_s}, torch::kFloat64);
  delta[0] = 1.0;
  cols.push_back(delta);
  t.names.push_back("delta");
  cols.push_back(torch::zeros({n_s}, torch::kFloat64));
  t.names.push_back("zero");
  auto gen = at::detail::createCPUGenerator(11);
  for (int r = 0; r < 4; ++r) {
    cols.push_back(torch::rand({n_s}, gen, torch::dtype(torch::kFloat64)) + 1e-3);
    t.names.push_back("random " + std::to_string(r));
  }
  // A wide dynamic range: values from about 1e-9 to 1e9.
  cols.push_back(torch::exp(torch::randn({n_s}, gen, torch::dtype(torch::kFloat64)) * 7.0));
  t.names.push_back("random log-normal");
  t.D = torch::stack(cols, 1);
  return t;
}

torch::Tensor cosine_grid() {
  return torch::cat({torch::linspace(0.0, 1.0, 2001, torch::kFloat64),
                     torch::tensor({0.0, 1e-12, 1e-7, 1e-3, 1.0 - 1e-7, 1.0 - 1e-12, 1.0}, torch::kFloat64)});
}

struct TableSize {
  int64_t n_s, n_t;
};
const std::vector<TableSize> kSizes = {{90, 64}, {16, 8}, {90, 2}, {2, 2}};

TEST(BrdfFresnel, SchlickIsF0AtNormalIncidenceOneAtGrazingAndOneFormForScalarsAndTensors) {
  // F(i.h = 1) = F0, F(i.h = 0) = 1, and (1 - c)^5 in between; the scalar and tensor forms round alike.
  const double f0 = 0.04;
  EXPECT_EQ(den::schlick_fresnel(f0, den::schlick_weight(1.0)), f0);
  EXPECT_EQ(den::schlick_fresnel(f0, den::schlick_weight(0.0)), 1.0);
  EXPECT_EQ(den::schlick_fresnel(0.04f, den::schlick_weight(1.0f)), 0.04f);
  auto c = torch::linspace(0.0, 1.0, 101, torch::kFloat64);
  auto w = den::schlick_weight(c);
  auto F = den::schlick_fresnel(f0, w);
  auto F_t = den::schlick_fresnel(torch::full({101}, f0, torch::kFloat64), w);
  EXPECT_TRUE(torch::equal(F, F_t));
  EXPECT_LT((w - (1.0 - c).pow(5)).abs().max().item<double>(), 1e-15);
  for (int64_t k = 0; k < 101; ++k) {
    const double ck = c[k].item<double>();
    EXPECT_EQ(w[k].item<double>(), den::schlick_weight(ck)) << "c = " << ck;
    EXPECT_EQ(F[k].item<double>(), den::schlick_fresnel(f0, den::schlick_weight(ck))) << "c = " << ck;
  }
}

TEST(BrdfShadowing, IsOneAtTheNormalAndWithinZeroOne) {
  for (auto sz : kSizes) {
    auto tables = den::make_brdf_tables(sz.n_s, sz.n_t, torch::kFloat64);
    auto nt = test_tables(sz.n_s);
    auto D = nt.D.unsqueeze(-1);  // [n_s, K, 1]
    auto cos = cosine_grid();
    auto S = den::shadowing(cos, D, tables);  // [X, K, 1]
    ASSERT_EQ(S.size(0), cos.size(0));
    EXPECT_TRUE(torch::isfinite(S).all().item<bool>());
    EXPECT_GE(S.min().item<double>(), 0.0);
    EXPECT_LE(S.max().item<double>(), 1.0);
    auto at_normal = den::shadowing(torch::ones({1}, torch::kFloat64), D, tables).reshape({-1});
    auto at_zero = den::shadowing(torch::zeros({1}, torch::kFloat64), D, tables).reshape({-1});
    for (int64_t k = 0; k < at_normal.size(0); ++k) {
      SCOPED_TRACE(nt.names[k] + " n_s " + std::to_string(sz.n_s) + " n_t " + std::to_string(sz.n_t));
      // Exact: the last row of A is q itself, so k_s and Lambda(n) are the same sums (measured: 1 to the bit for
      // every table and size).
      EXPECT_EQ(at_normal[k].item<double>(), 1.0);
      EXPECT_EQ(at_zero[k].item<double>(), 0.0);
    }
  }
}

TEST(BrdfShadowing, UnclampedRatioStaysBelowOne) {
  // den::shadowing clamps to [0, 1]; the bound must hold before the clamp too (docs/design.md 3: Lambda >= (k.n) k_s
  // at the nodes and both sides linear in mu between them), up to rounding. Measured max of
  // mu k_s / Lambda - 1 over the grid and all tables and sizes: 8.9e-16 (4 ulp). Asserted: 4e-15, a rounding
  // bound: interpolating Lambda in theta instead of mu breaks it by ~1e-3.
  double worst = -1.0;
  for (auto sz : kSizes) {
    auto tables = den::make_brdf_tables(sz.n_s, sz.n_t, torch::kFloat64);
    auto D = test_tables(sz.n_s).D.unsqueeze(-1);
    auto st = den::shadow_tables(D, tables);
    auto cos = cosine_grid();
    auto lambda = den::interpolate_table(st.lambda, den::shadow_lookup(cos, sz.n_t));  // [X, K, 1]
    auto ratio = cos.view({-1, 1, 1}) * st.ks / lambda;
    EXPECT_TRUE(torch::isfinite(ratio).all().item<bool>());
    worst = std::max(worst, ratio.max().item<double>() - 1.0);
  }
  std::printf("[ measured ] max(mu k_s / Lambda) - 1 = %.3g\n", worst);
  EXPECT_LE(worst, 4e-15);
}

// k_s - 1 of an analytic normalised lobe tabulated with n_s samples.
double ks_error(int64_t n_s, const std::function<torch::Tensor(const torch::Tensor&)>& ndf) {
  return den::specular_weights(n_s).dot(den::tabulate_ndf(n_s, ndf)).item<double>() - 1.0;
}

struct LobeBound {
  double alpha, bound;
};

void check_lobe(const char* name, const std::function<torch::Tensor(const torch::Tensor&, double)>& ndf,
                const std::vector<LobeBound>& bounds) {
  for (auto b : bounds) {
    SCOPED_TRACE(std::string(name) + " alpha " + std::to_string(b.alpha));
    auto f = [&](const torch::Tensor& th) { return ndf(th, b.alpha); };
    const double e90 = ks_error(90, f), e360 = ks_error(360, f);
    std::printf("[ measured ] %s alpha %.2f: k_s - 1 = %.3g (n_s 90), %.3g (n_s 360)\n", name, b.alpha, e90, e360);
    EXPECT_LE(std::abs(e90), b.bound);
    // The error is the interpolant's (q is exact for it): second order in the sample spacing, so four times the
    // samples cut it about 16-fold. Asserted: at least 8-fold.
    EXPECT_LE(std::abs(e360), std::abs(e90) / 8.0);
  }
}

TEST(BrdfSpecularWeights, ExactForTheConstantTable) {
  // A constant table interpolates exactly: k_s of D = 1 is integral of (h.n) dw = pi. Measured q . 1 - pi:
  // 5.1e-13 at n_s = 2 (8 Gauss points across u in [1/2, 1] do not resolve pi^2 u sin(pi u^2) to rounding),
  // 0 .. 8.9e-16 for n_s = 3 .. 360. Asserted: 1e-12 at n_s = 2, 4e-15 otherwise.
  for (int64_t n_s : {2, 3, 4, 8, 16, 90, 360}) {
    const double e = den::specular_weights(n_s).sum().item<double>() - M_PI;
    std::printf("[ measured ] n_s %ld: q . 1 - pi = %.3g\n", static_cast<long>(n_s), e);
    EXPECT_NEAR(e, 0.0, n_s == 2 ? 1e-12 : 4e-15) << "n_s " << n_s;
  }
}

TEST(BrdfSpecularWeights, BeckmannLobeIsNormalised) {
  // Measured |q . D - 1| at n_s = 90: alpha 0.1: 1.69e-3, 0.2: 7.97e-4, 0.3: 4.81e-4, 0.5: 1.97e-4, 0.8: 3.3e-6
  // (the piecewise-linear-in-u interpolant's error, largest for the sharpest lobe). Asserted: about 1.2x that.
  check_lobe("beckmann", den::beckmann_ndf,
             {{0.1, 2.0e-3}, {0.2, 1.0e-3}, {0.3, 6.0e-4}, {0.5, 2.5e-4}, {0.8, 5e-6}});
}

TEST(BrdfSpecularWeights, GgxLobeIsNormalised) {
  // GGX's heavy tail is sampled out to theta_h = 88.0 degrees (u = 89/90) and clamped (flat) past the last sample.
  // Measured |q . D - 1| at n_s = 90: alpha 0.1: 1.47e-3, 0.2: 6.72e-4, 0.3: 3.87e-4, 0.5: 1.44e-4, 0.8: 1.82e-5.
  // Asserted: about 1.2x that.
  check_lobe("ggx", den::ggx_ndf, {{0.1, 1.8e-3}, {0.2, 8.0e-4}, {0.3, 4.7e-4}, {0.5, 1.8e-4}, {0.8, 2.2e-5}});
}

TEST(BrdfShadowingMatrix, LambdaAtNormalIsKsAndBoundsCosKs) {
  // Lambda(n) = k_s: the last row of A is q. Lambda(mu_t) >= mu_t k_s for every node and every non-negative
  // table, i.e. A[t, s] >= mu_t q[s] entry by entry (each hat basis is itself a non-negative isotropic NDF).
  for (auto sz : kSizes) {
    SCOPED_TRACE("n_s " + std::to_string(sz.n_s) + " n_t " + std::to_string(sz.n_t));
    auto tables = den::make_brdf_tables(sz.n_s, sz.n_t, torch::kFloat64);
    auto mu = torch::linspace(0.0, 1.0, sz.n_t, torch::kFloat64).unsqueeze(1);  // [n_t, 1]
    EXPECT_TRUE(torch::equal(tables.A[sz.n_t - 1], tables.q));
    // Entry-wise: (A - mu q) / q >= 0 up to rounding. Measured minimum: -5.2e-16 (n_s 90, n_t 64), -3.6e-16
    // (16, 8), 0 (n_t 2). Asserted: >= -2e-15.
    auto slack = (tables.A - mu * tables.q.unsqueeze(0)) / tables.q.unsqueeze(0);
    const double min_slack = slack.min().item<double>();
    std::printf("[ measured ] n_s %ld n_t %ld: min (A - mu q) / q = %.3g\n", static_cast<long>(sz.n_s),
                static_cast<long>(sz.n_t), min_slack);
    EXPECT_GE(min_slack, -2e-15);
    auto nt = test_tables(sz.n_s);
    auto ks = torch::matmul(tables.q, nt.D);       // [K]
    auto lambda = torch::matmul(tables.A, nt.D);   // [n_t, K]
    for (int64_t k = 0; k < ks.size(0); ++k) {
      SCOPED_TRACE(nt.names[k]);
      const double ksk = ks[k].item<double>();
      EXPECT_NEAR(lambda[sz.n_t - 1][k].item<double>(), ksk, 1e-15 * std::abs(ksk));
      for (int64_t t = 0; t < sz.n_t; ++t)
        EXPECT_GE(lambda[t][k].item<double>(), mu[t][0].item<double>() * ksk * (1 - 1e-14)) << "node " << t;
    }
  }
}

TEST(BrdfReciprocity, SwappingLightAndViewLeavesRhoUnchanged) {
  // rho(i, o) = rho(o, i) in float64, shadowing and Fresnel each on and off (Schlick uses i.h = o.h). Measured max
  // relative difference: 4.3e-15 (rounding of i.h against o.h and of the product order). Asserted: 1e-12.
  const int64_t n_p = 40, m = 8;
  auto gen = at::detail::createCPUGenerator(5);
  auto dirs = [&] {
    auto theta = torch::rand({n_p * m}, gen, torch::dtype(torch::kFloat64)) * (89.9 * M_PI / 180.0);
    auto phi = torch::rand({n_p * m}, gen, torch::dtype(torch::kFloat64)) * (2 * M_PI);
    return den::spherical_direction(theta, phi).view({n_p, m, 3});
  };
  auto wi = dirs(), wo = dirs();
  auto n = torch::tensor({0.0, 0.0, 1.0}, torch::kFloat64).view({1, 1, 3});
  auto P_io = den::cosines_from_directions(n, wi, wo);
  auto P_oi = den::cosines_from_directions(n, wo, wi);
  auto base = den::random_layer_case(2, 2, 3, 3, den::BrdfOptions(), torch::kFloat64, 5);
  auto f0 = torch::tensor({0.04, 0.2, 0.5}, torch::kFloat64);  // large F0: the Fresnel term matters
  double worst = 0.0;
  for (bool shadowing : {true, false})
    for (bool fresnel : {true, false}) {
      SCOPED_TRACE(std::string("shadowing ") + (shadowing ? "on" : "off") + " fresnel " + (fresnel ? "on" : "off"));
      auto opt = den::BrdfOptions().shadowing(shadowing).fresnel(fresnel);
      const den::TabulatedSvbrdf model(base.B, f0, opt);
      auto rho_io = den::eval_bases(model, den::make_observation_terms(P_io, opt));
      auto rho_oi = den::eval_bases(model, den::make_observation_terms(P_oi, opt));
      ASSERT_GT(rho_io.abs().min().item<double>(), 0.0);
      const double rel = ((rho_io - rho_oi).abs() / rho_io.abs()).max().item<double>();
      worst = std::max(worst, rel);
      EXPECT_LE(rel, 1e-12);
    }
  std::printf("[ measured ] reciprocity max relative difference = %.3g\n", worst);
}

std::vector<den::LayerCase> all_cases(torch::ScalarType dtype) {
  std::vector<den::LayerCase> cases = {den::random_layer_case(8, 6, 3, 3, den::BrdfOptions(), dtype, 7)};
  auto extremes = den::extreme_layer_cases(dtype, 7);
  cases.insert(cases.end(), extremes.begin(), extremes.end());
  return cases;
}

struct Outputs {
  torch::Tensor rp, dm;
};

// Forward of RP and DM through the kernels (S from the detached table).
Outputs kernel_forward(const den::LayerCase& c) {
  auto obs = den::prepare(c.obs, c.brdf, c.name);
  const den::TabulatedSvbrdf model(c.B, c.f0, c.brdf);
  const auto& st = model.shadow();
  Outputs o;
  o.rp = den::reprojection_forward(c.z, c.B, model.f0(), obs.terms, st, obs.radiance);
  o.dm = den::distance_measure_forward(c.B, model.f0(), obs.terms, st, obs.rho_obs, obs.dm_weight);
  return o;
}

TEST(BrdfKernels, MatchThePlainTensorReference) {
  // Kernels against render(z, eval_bases(...)) and distance_measure(...), float64, relative to max |reference|.
  // Measured: RP <= 3.1e-16, DM <= 4.5e-16 over all cases. Asserted: 1e-12.
  double worst_rp = 0, worst_dm = 0;
  for (const auto& c : all_cases(torch::kFloat64)) {
    SCOPED_TRACE(c.name);
    auto obs = den::prepare(c.obs, c.brdf, c.name);
    auto rho_c = den::eval_bases(den::TabulatedSvbrdf(c.B, c.f0, c.brdf), obs.terms);
    auto rp_ref = den::render(c.z, rho_c, obs.radiance);
    auto dm_ref = den::distance_measure(rho_c, obs.rho_obs, obs.dm_weight);
    auto k = kernel_forward(c);
    const double e_rp = rel_to_max(k.rp, rp_ref), e_dm = rel_to_max(k.dm, dm_ref);
    std::printf("[ measured ] kernel vs reference %-28s RP %.3g DM %.3g\n", c.name.c_str(), e_rp, e_dm);
    worst_rp = std::max(worst_rp, e_rp);
    worst_dm = std::max(worst_dm, e_dm);
    EXPECT_LE(e_rp, 1e-12);
    EXPECT_LE(e_dm, 1e-12);
  }
  std::printf("[ measured ] kernel vs reference max: RP %.3g DM %.3g\n", worst_rp, worst_dm);
}

TEST(BrdfKernels, MatchTheReferenceAtATrainingBatchOfSixtyFourBlocks) {
  // The small cases above have at most 15 points: one reduction block of the backward kernels. A training
  // batch (1024 points) is split into all 64 blocks, each summing into its own buffer; forward and both
  // gradients against autograd through the reference, float64, every model variant, relative to max |reference|.
  ASSERT_EQ(den::detail::reduction_blocks(1024), 64);
  for (const auto& brdf : {den::BrdfOptions(), den::BrdfOptions().shadowing(false), den::BrdfOptions().fresnel(false),
                           den::BrdfOptions().colocated(true).fresnel(false)}) {
    SCOPED_TRACE(den::describe(brdf));
    auto c = den::random_layer_case(1024, 12, 9, 3, brdf, torch::kFloat64, 11);
    auto obs = den::prepare(c.obs, c.brdf, "batch");
    auto B = c.B.clone().requires_grad_(true), z = c.z.clone().requires_grad_(true);
    const den::TabulatedSvbrdf model(B, c.f0, c.brdf);
    auto R = torch::randn({1024, 12, 3}, torch::kFloat64);
    auto probe = torch::randn({1024, 9}, torch::kFloat64);
    auto rp_ref = den::render(z, den::eval_bases(model, obs.terms), obs.radiance);
    auto dm_ref = den::distance_measure(den::eval_bases(model, obs.terms), obs.rho_obs, obs.dm_weight);
    auto g_ref = torch::autograd::grad({(rp_ref * R).sum()}, {z, B});
    auto gd_ref = torch::autograd::grad({(dm_ref * probe).sum()}, {B});
    auto rp = den::reprojection(z, model, obs);
    auto dm = den::distance_measure_layer(model, obs);
    auto g = torch::autograd::grad({(rp * R).sum()}, {z, B});
    auto gd = torch::autograd::grad({(dm * probe).sum()}, {B});
    // Measured (4 variants): forward <= 3.7e-16, gradients <= 7.4e-16 (summation order). Asserted: 1e-12.
    EXPECT_LE(rel_to_max(rp, rp_ref), 1e-12);
    EXPECT_LE(rel_to_max(dm, dm_ref), 1e-12);
    EXPECT_LE(rel_to_max(g[0], g_ref[0]), 1e-12);
    EXPECT_LE(rel_to_max(g[1], g_ref[1]), 1e-12);
    EXPECT_LE(rel_to_max(gd[0], gd_ref[0]), 1e-12);
    std::printf("[ measured ] batch 1024 (%s): RP %.3g DM %.3g dz %.3g dB %.3g dB(DM) %.3g\n",
                den::describe(brdf).c_str(), rel_to_max(rp, rp_ref), rel_to_max(dm, dm_ref),
                rel_to_max(g[0], g_ref[0]), rel_to_max(g[1], g_ref[1]), rel_to_max(gd[0], gd_ref[0]));
  }
}

den::LayerCase to_float32(const den::LayerCase& c) {
  den::LayerCase f = c;
  f.obs.I = c.obs.I.to(torch::kFloat32);
  f.obs.P = c.obs.P.to(torch::kFloat32);
  f.obs.L = c.obs.L.to(torch::kFloat32);
  f.B = c.B.to(torch::kFloat32);
  f.z = c.z.to(torch::kFloat32);
  f.f0 = c.f0.to(torch::kFloat32);
  return f;
}

TEST(BrdfPrecision, Float32AgreesWithFloat64) {
  // The float64 case rounded to float32 (inputs included), forward of RP and DM through the kernels; the error
  // is relative to the max |float64 output| of the case. Measured (printed per case): RP 1.3e-7 (random) ..
  // 1.46e-6 (colocated), DM 6e-8 (random) .. 1.83e-6 (grazing-and-normal-angles). Asserted: 3e-6.
  double worst_rp = 0, worst_dm = 0;
  for (const auto& c : all_cases(torch::kFloat64)) {
    SCOPED_TRACE(c.name);
    auto o64 = kernel_forward(c);
    auto o32 = kernel_forward(to_float32(c));
    EXPECT_EQ(o32.rp.scalar_type(), torch::kFloat32);
    const double e_rp = rel_to_max(o32.rp, o64.rp), e_dm = rel_to_max(o32.dm, o64.dm);
    std::printf("[ measured ] float32 vs float64 %-28s RP %.3g DM %.3g\n", c.name.c_str(), e_rp, e_dm);
    worst_rp = std::max(worst_rp, e_rp);
    worst_dm = std::max(worst_dm, e_dm);
    EXPECT_LE(e_rp, 3e-6);
    EXPECT_LE(e_dm, 3e-6);
  }
  std::printf("[ measured ] float32 vs float64 max: RP %.3g DM %.3g\n", worst_rp, worst_dm);
}

}  // namespace
