// den::shadow_tables / den::shadowing against an independent quadrature (tests/reference_brdf.h): what keeps an
// all-zero table (a pure-diffuse basis) finite must not move S of any non-zero table, however small its k_s.
// Cases (n_s = 90, n_t = 64, float64): a delta-like lobe (50 in the first sample only, k_s ~ 1.2e-6, its Lambda
// integrand confined to theta_h < (pi/2) / 90^2), and tabulated Beckmann lobes of alpha 0.02 (narrow) and 0.5
// (broad), at theta_k in {0, 0.6, 1.2, 1.5 rad, 89.99 deg}.
#include <gtest/gtest.h>

#include "reference_brdf.h"

#include <den/brdf/shadowing.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

namespace {
constexpr int64_t kNs = 90, kNt = 64;

struct Lobe {
  std::string name;
  std::vector<double> D;
  den_ref::Quadrature q;
};

std::vector<Lobe> lobes() {
  std::vector<double> delta(kNs, 0.0);
  delta[0] = 50.0;
  den_ref::Quadrature fine_first;
  // The delta lobe's integrand is all in segment 0 (u < 1/90): integrate it on 1024 panels.
  fine_first.first_segment_panels = 1024;
  return {{"delta", delta, fine_first},
          {"beckmann 0.02", den_ref::tabulate(kNs, [](double t) { return den_ref::beckmann(t, 0.02); }), {}},
          {"beckmann 0.5", den_ref::tabulate(kNs, [](double t) { return den_ref::beckmann(t, 0.5); }), {}}};
}

const std::vector<double> kThetas = {0.0, 0.6, 1.2, 1.5, 89.99 * M_PI / 180.0};

torch::Tensor column(const std::vector<double>& D) {
  return torch::tensor(D, torch::kFloat64).view({kNs, 1, 1});
}

double den_shadowing(const std::vector<double>& D, double mu, torch::ScalarType dtype = torch::kFloat64) {
  auto tables = den::make_brdf_tables(kNs, kNt, dtype);
  return den::shadowing(torch::tensor({mu}, dtype), column(D).to(dtype), tables).item<double>();
}

// The reference's own error, estimated by halving its steps (Simpson: the error falls 16-fold per halving on
// the smooth pieces): measured at most 1.6e-10 relative over all cases; asserted 1e-9. den's A integrates each
// table segment by 8-point Gauss-Legendre, also across the rim kink of the phi integral (theta_h = pi/2 - theta_k,
// where the integrand's second derivative is singular), which the reference splits at: measured gap den vs
// reference at most 1.4e-8 relative for these lobes (alpha 0.5 at 1.2 rad) and 3.3e-8 for the flat lobe
// (0.6 rad). Asserted: 1e-7,
// 280 times below the 2.8e-5 that an absolute regulariser (1e-10 of the all-ones table) moves the delta lobe's
// S at 0.6 rad (2.3e-4 at 1.2 rad, 1.7e-3 at 1.5 rad, 0.39 relative at 89.99 deg).
constexpr double kTolerance = 1e-7;
constexpr double kReferenceSelfTolerance = 1e-9;

TEST(ShadowRegulariser, NonZeroTablesMatchAnIndependentQuadrature) {
  for (auto& lobe : lobes()) {
    den_ref::Shadowing ref(lobe.D, kNt, lobe.q);
    auto fine_q = lobe.q;
    fine_q.u_panels *= 2;
    fine_q.phi_panels *= 2;
    fine_q.first_segment_panels *= 2;
    den_ref::Shadowing fine(lobe.D, kNt, fine_q);
    for (double theta : kThetas) {
      SCOPED_TRACE(lobe.name + " theta_k " + std::to_string(theta));
      const double mu = std::cos(theta);
      const double s_den = den_shadowing(lobe.D, mu), s_ref = ref.S(mu), s_fine = fine.S(mu);
      std::printf("[ measured ] %-14s theta_k %.6f: S den %.15g, reference %.15g, rel gap %.2g, reference "
                  "self-error %.2g\n",
                  lobe.name.c_str(), theta, s_den, s_ref, std::abs(s_den / s_ref - 1.0),
                  std::abs(s_fine / s_ref - 1.0));
      ASSERT_GT(s_ref, 0.0);
      EXPECT_LE(std::abs(s_fine / s_ref - 1.0), kReferenceSelfTolerance) << "the reference is not converged";
      EXPECT_LE(std::abs(s_den / s_ref - 1.0), kTolerance);
    }
  }
}

TEST(ShadowRegulariser, LeavesLambdaOfNonZeroTablesExactlyAD) {
  // Nothing is added to a non-zero column: lambda is the plain product A D and k_s its last row, bit for bit,
  // so S is the unregularised ratio. Checked in both dtypes (float32 is where a floor of the dtype's smallest
  // normal number could first reach a real table).
  for (auto dtype : {torch::kFloat64, torch::kFloat32}) {
    auto tables = den::make_brdf_tables(kNs, kNt, dtype);
    for (auto& lobe : lobes()) {
      SCOPED_TRACE(lobe.name + (dtype == torch::kFloat32 ? " float32" : " float64"));
      auto D = column(lobe.D).to(dtype);
      auto st = den::shadow_tables(D, tables);
      auto plain = torch::matmul(tables.A, D.reshape({kNs, 1})).reshape({kNt, 1, 1});
      EXPECT_TRUE(torch::equal(st.lambda, plain));
      EXPECT_TRUE(torch::equal(st.ks, plain[kNt - 1]));
    }
  }
  // The delta lobe at 89.99 deg, where an absolute regulariser (1e-10 of the all-ones table) moves S from
  // 0.857 (the reference) to 0.519: S against the same ratio computed here from the plain product, interpolated
  // by hand.
  auto tables = den::make_brdf_tables(kNs, kNt, torch::kFloat64);
  auto D = column(lobes()[0].D);
  auto lambda = torch::matmul(tables.A, D.reshape({kNs, 1})).reshape({kNt});
  const double mu = std::cos(89.99 * M_PI / 180.0), t = mu * (kNt - 1);
  const int64_t i = static_cast<int64_t>(std::floor(t));
  const double w = t - static_cast<double>(i);
  const double lam = (1 - w) * lambda[i].item<double>() + w * lambda[i + 1].item<double>();
  const double unregularised = mu * lambda[kNt - 1].item<double>() / lam;
  const double s = den_shadowing(lobes()[0].D, mu);
  std::printf("[ measured ] delta lobe at 89.99 deg: S %.15g, unregularised %.15g\n", s, unregularised);
  EXPECT_LE(std::abs(s / unregularised - 1.0), 1e-12);
}

TEST(ShadowRegulariser, AllZeroTableGetsTheFlatLobe) {
  // A pure-diffuse basis: S is that of a flat lobe (every sample equal: S does not depend on the scale), finite
  // and in [0, 1], instead of 0 / 0. Compared with den's all-ones table (the same A, summed in another order:
  // measured 3.3e-16 apart, asserted 1e-14) and with the reference quadrature of the flat lobe.
  auto tables = den::make_brdf_tables(kNs, kNt, torch::kFloat64);
  auto cos = torch::cat({torch::linspace(0.0, 1.0, 201, torch::kFloat64),
                         torch::tensor({1e-12, 1e-7, 1e-3, 1.0 - 1e-7}, torch::kFloat64)});
  auto zero = torch::zeros({kNs, 1, 1}, torch::kFloat64);
  auto S = den::shadowing(cos, zero, tables).reshape({-1});
  auto S_ones = den::shadowing(cos, torch::ones({kNs, 1, 1}, torch::kFloat64), tables).reshape({-1});
  EXPECT_TRUE(torch::isfinite(S).all().item<bool>());
  EXPECT_GE(S.min().item<double>(), 0.0);
  EXPECT_LE(S.max().item<double>(), 1.0);
  const double gap_ones = (S - S_ones).abs().max().item<double>();
  std::printf("[ measured ] all-zero vs all-ones table: max |S gap| = %.2g\n", gap_ones);
  EXPECT_LE(gap_ones, 1e-14);
  den_ref::Shadowing flat(std::vector<double>(kNs, 1.0), kNt);
  for (double theta : kThetas) {
    const double mu = std::cos(theta);
    const double s = den::shadowing(torch::tensor({mu}, torch::kFloat64), zero, tables).item<double>();
    EXPECT_NEAR(s, flat.S(mu), kTolerance * flat.S(mu)) << "theta_k " << theta;
  }
  // Grazing: Lambda(0) of a flat lobe is half of k_s (the lit half of the hemisphere at k.h = sin(theta_h) cos
  // (phi)), so S is far from 0 / 0 just above the horizon: S(mu) ~ 2 mu.
  EXPECT_GT(den::shadowing(torch::tensor({1e-3}, torch::kFloat64), zero, tables).item<double>(), 1e-3);
}

TEST(ShadowRegulariser, OneAtTheNormalToTheBit) {
  for (auto dtype : {torch::kFloat64, torch::kFloat32}) {
    auto all = lobes();
    all.push_back({"zero", std::vector<double>(kNs, 0.0), {}});
    for (auto& lobe : all) {
      SCOPED_TRACE(lobe.name + (dtype == torch::kFloat32 ? " float32" : " float64"));
      EXPECT_EQ(den_shadowing(lobe.D, 1.0, dtype), 1.0);
      EXPECT_EQ(den_shadowing(lobe.D, 0.0, dtype), 0.0);
    }
  }
}

TEST(ShadowRegulariser, DifferentiableInTheTable) {
  // The exact mode differentiates through S: autograd's gradient of sum S(mu) in D matches central finite
  // differences for the non-zero lobes, at the angles where the bound S <= 1 is not active (S < 1 - 1e-5; where
  // a lobe lies wholly in k's lit hemisphere, S = 1 and the clamp makes S one-sided in D), and is finite (zero)
  // for the all-zero table, whose S is the flat lobe's whatever direction D leaves zero in. Sample k's step moves
  // every Lambda node S reads by at most 1e-6 relative (h_k = 1e-6 min_t Lambda_t(D) / Lambda_t(e_k), e_k the
  // unit table, by the reference quadrature; near grazing the delta lobe's Lambda is ~1e-5 of its k_s, so a
  // step scaled by k_s alone would be far outside the linear range): truncation ~1e-12, round-off ~1e-16 / 1e-6
  // of the gradient's scale. Measured relative gap at most 2.5e-10; asserted 1e-7.
  auto tables = den::make_brdf_tables(kNs, kNt, torch::kFloat64);
  for (auto& lobe : lobes()) {
    SCOPED_TRACE(lobe.name);
    std::vector<double> mus;
    for (double theta : kThetas)
      if (den_shadowing(lobe.D, std::cos(theta)) < 1.0 - 1e-5) mus.push_back(std::cos(theta));
    ASSERT_FALSE(mus.empty());
    auto cos = torch::tensor(mus, torch::kFloat64);
    auto f = [&](const std::vector<double>& d) { return den::shadowing(cos, column(d), tables).sum().item<double>(); };
    auto D = column(lobe.D).requires_grad_(true);
    den::shadowing(cos, D, tables).sum().backward();
    auto grad = D.grad().reshape({kNs});
    ASSERT_TRUE(torch::isfinite(grad).all().item<bool>());
    const double scale = grad.abs().max().item<double>();
    ASSERT_GT(scale, 0.0);
    // The nodes S reads at these angles: both ends of each bracket, and the last (k_s).
    std::vector<int> nodes = {static_cast<int>(kNt - 1)};
    for (double mu : mus) {
      const int t = static_cast<int>(std::floor(mu * (kNt - 1)));
      nodes.push_back(t);
      if (t + 1 < kNt) nodes.push_back(t + 1);
    }
    den_ref::Shadowing ref(lobe.D, kNt, lobe.q);
    double worst = 0.0;
    for (int k : {0, 1, 2, 5, 10, 30, 60, 89}) {
      std::vector<double> unit(kNs, 0.0);
      unit[k] = 1.0;
      den_ref::Shadowing unit_ref(unit, kNt, lobe.q);
      double h = std::numeric_limits<double>::infinity();
      for (int t : nodes) h = std::min(h, 1e-6 * ref.lambda_node(t) / unit_ref.lambda_node(t));
      auto plus = lobe.D, minus = lobe.D;
      plus[k] += h;
      minus[k] -= h;
      const double fd = (f(plus) - f(minus)) / (2.0 * h);
      worst = std::max(worst, std::abs(fd - grad[k].item<double>()) / scale);
    }
    std::printf("[ measured ] %s (%zu angles): max |fd - autograd| / max |grad| = %.2g\n", lobe.name.c_str(),
                mus.size(), worst);
    EXPECT_LE(worst, 1e-7);
  }
  std::vector<double> all_mus;
  for (double theta : kThetas) all_mus.push_back(std::cos(theta));
  auto cos = torch::tensor(all_mus, torch::kFloat64);
  auto zero = torch::zeros({kNs, 1, 1}, torch::kFloat64).requires_grad_(true);
  den::shadowing(cos, zero, tables).sum().backward();
  ASSERT_TRUE(torch::isfinite(zero.grad()).all().item<bool>());
  EXPECT_EQ(zero.grad().abs().max().item<double>(), 0.0) << "the flat lobe's S moved with the all-zero table";
}

}  // namespace
