// Measured RGL materials on the real files (den/brdf/rgl_material.h): eval reproduces the stored samples at
// their own nodes, reciprocity as far as the measurement holds it, the white furnace, the NDF's nodes and
// normalisation, and the throughput. Skipped without ../shared/data/rgl.
#include <gtest/gtest.h>

#include <den/brdf/rgl_material.h>
#include <den/brdf/rgl_warp.h>
#include <den/io/tensor_file.h>

#include "rgl_test_support.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

using namespace den::test;

namespace {

double theta2u(double theta) { return std::sqrt(theta * (2.0 / kPi)); }

// The directions o = reflect(i, m) for m over a midpoint grid of n x n cells in the VNDF's own coordinates
// (theta_m = (pi/2) u_x^2, phi_m = 2 pi u_y - pi): wo [n^2, 3] and the quadrature weight of each cell, the
// Jacobian d(omega_o) / d(u_x, u_y) = 4 (i.m) 2 pi^2 u_x sin(theta_m) over n^2 (0 where i.m <= 0: those m
// reflect i into directions the other half already covers). The sqrt mapping packs cells near the specular
// peak, which is what a glossy lobe needs.
struct HalfVectorGrid {
  torch::Tensor wo, weight;
};
HalfVectorGrid half_vector_grid(const double wi[3], int64_t n) {
  auto u = (torch::arange(n, torch::kFloat64) + 0.5) / static_cast<double>(n);
  auto grid = torch::meshgrid({u, u}, "ij");
  auto ux = grid[0].reshape({-1}), uy = grid[1].reshape({-1});
  auto theta = (kPi / 2) * ux * ux, phi = 2 * kPi * uy - kPi;
  auto m =
      torch::stack({torch::cos(phi) * torch::sin(theta), torch::sin(phi) * torch::sin(theta), torch::cos(theta)}, 1);
  auto dot = m.select(1, 0) * wi[0] + m.select(1, 1) * wi[1] + m.select(1, 2) * wi[2];
  auto wo = 2 * dot.unsqueeze(1) * m - torch::tensor({wi[0], wi[1], wi[2]}, torch::kFloat64);
  wo = wo / wo.norm(2, 1, true);
  auto weight = (4 * dot * 2 * kPi * kPi * ux * torch::sin(theta)).clamp_min(0.0) / static_cast<double>(n * n);
  return {wo, weight};
}

// Per channel: the integral of f cos(theta_o) over the hemisphere, on an n x n grid.
std::vector<double> furnace(const den::RglMaterial& m, double theta_i, int64_t n) {
  const double wi[3] = {std::sin(theta_i), 0.0, std::cos(theta_i)};
  const auto g = half_vector_grid(wi, n);
  const auto f = m.eval(torch::tensor({wi[0], wi[1], wi[2]}, torch::kFloat64).expand_as(g.wo).contiguous(), g.wo);
  const auto e = (f * (g.wo.select(1, 2) * g.weight).unsqueeze(1)).sum(0);
  return to_vector(e);
}

}  // namespace

// 1. At a stored sample, eval returns the stored value. For each theta_i node (any phi_i) and each node s of
// the rgb grid, the FORWARD warp (RglMarginal2D::sample, not the inverse eval uses) maps s to a half vector
// u_m; o = reflect(i, m). eval must invert that back to s, so it returns exactly
//   rgb[theta_i, c, s] * D(u_m) / (4 sigma(u_i)) / cos(theta_o),
// with D and sigma interpolated here from the raw tables. Skipped nodes: the u_x = 0 column (theta_m = 0, its
// phi undefined), the phi rows 0 and n - 1 (phi_m = -pi and +pi are one direction: the seam), and o below
// 0.01 above the horizon.
TEST(RglMaterial, ReproducesStoredSamplesAtTheirNodes) {
  REQUIRE_RGL();
  for (const auto& name : kMaterials) {
    SCOPED_TRACE(name);
    const auto fields = den::read_tensor_file(rgl_file(name));
    const auto material = den::RglMaterial::load(rgl_file(name));
    const auto& vndf = fields.at("vndf");
    const auto theta_nodes = to_vector(fields.at("theta_i"));
    const auto rgb = fields.at("rgb").contiguous();
    const auto ndf_row = to_vector(fields.at("ndf")[0]), sigma_row = to_vector(fields.at("sigma")[0]);
    const den::RglMarginal2D warp(to_vector(vndf), vndf.size(3), vndf.size(2),
                                  {to_vector(fields.at("phi_i")), theta_nodes}, 1, true);
    const int64_t n = rgb.size(4);
    std::vector<double> wi, wo, expected;
    for (size_t t = 0; t < theta_nodes.size(); ++t) {
      const double theta = theta_nodes[t];
      if (std::cos(theta) < 0.01) continue;  // the grazing node: i itself sits at the horizon
      // A different azimuth per node (isotropic: only phi_m - phi_i matters), some past +-pi/2 so that
      // phi_m - phi_i crosses the atan2 seam. At normal incidence phi_i is undefined: eval takes atan2(0, 0) = 0.
      const double phi_i = theta == 0.0 ? 0.0 : -2.5 + 0.8 * static_cast<double>(t);
      const double i[3] = {std::sin(theta) * std::cos(phi_i), std::sin(theta) * std::sin(phi_i), std::cos(theta)};
      const double params[2] = {0.0, theta};  // the VNDF's phi_i has one node (isotropic)
      const auto w = warp.weights(params);
      for (int64_t b = 1; b + 1 < n; ++b) {
        for (int64_t a = 1; a < n; ++a) {
          const auto u = warp.sample(w, static_cast<double>(a) / (n - 1), static_cast<double>(b) / (n - 1));
          const double theta_m = (kPi / 2) * u[0] * u[0], phi_m = (2 * u[1] - 1) * kPi + phi_i;
          const double m[3] = {std::cos(phi_m) * std::sin(theta_m), std::sin(phi_m) * std::sin(theta_m),
                               std::cos(theta_m)};
          const double d = i[0] * m[0] + i[1] * m[1] + i[2] * m[2];
          const double o[3] = {2 * d * m[0] - i[0], 2 * d * m[1] - i[1], 2 * d * m[2] - i[2]};
          if (o[2] < 0.01) continue;
          const double scale = interp_u(ndf_row, u[0]) / (4 * interp_u(sigma_row, theta2u(theta))) / o[2];
          wi.insert(wi.end(), i, i + 3);
          wo.insert(wo.end(), o, o + 3);
          for (int64_t c = 0; c < 3; ++c) expected.push_back(rgb[0][t][c][b][a].item<double>() * scale);
        }
      }
    }
    const int64_t k = static_cast<int64_t>(expected.size() / 3);
    ASSERT_GT(k, 2000);
    const auto f = material.eval(torch::tensor(wi, torch::kFloat64).reshape({k, 3}),
                                 torch::tensor(wo, torch::kFloat64).reshape({k, 3}));
    const auto want = torch::tensor(expected, torch::kFloat64).reshape({k, 3});
    const auto err = (f - want).abs() / (want.abs() + 1e-6 * want.abs().max());
    std::printf("[%s] %lld stored samples reproduced, max relative error %.3g\n", name.c_str(),
                static_cast<long long>(k), err.max().item<double>());
    EXPECT_LT(err.max().item<double>(), 1e-6);
  }
}

// 2. Reciprocity on random pairs, both directions within 70 degrees of the normal (towards grazing, f is the
// stored f cos(theta_o) divided by a vanishing cosine, and the measurement's error with it). Measured data is
// not exactly reciprocal: f(i, o) and f(o, i) come from different theta_i slices (8 measured incidences) and
// different patches of their warped 32 x 32 (64 x 64) grids. The four files give (20000 pairs, 3 channels):
//   material          median   p90      (f cos(theta_o): median)
//   paper_white       0.012    0.037    (0.30)
//   cc_ibiza_sunset   0.30     1.25     (0.43)
//   satin_rosaline    0.014    0.052    (0.30)
//   cg_sunflower      0.021    0.26     (0.24)
// cc_ibiza_sunset, a colour-shifting film, is dark away from its lobe (median f 0.002 / sr) where its rgb
// samples are noise-level (they go negative); it stays at 0.12 even with both directions on theta_i nodes, so
// that is the data, not the interpolation. The bounds are these figures with margin. The same measure on
// f cos(theta_o), Mitsuba's eval value, is far worse for the three others: eval divides the cosine out.
TEST(RglMaterial, IsReciprocalWithinTheMeasurement) {
  REQUIRE_RGL();
  struct Bound {
    std::string name;
    double median, p90;
  };
  const std::vector<Bound> bounds = {{"paper_white", 0.03, 0.08},
                                     {"cc_ibiza_sunset", 0.45, 1.6},
                                     {"satin_rosaline", 0.03, 0.1},
                                     {"cg_sunflower", 0.05, 0.4}};
  const auto wi = hemisphere(20000, 11), wo = hemisphere(20000, 12);
  const auto cos_i = wi.select(1, 2).unsqueeze(1), cos_o = wo.select(1, 2).unsqueeze(1);
  const auto inside = (torch::min(cos_i, cos_o) > std::cos(70 * kPi / 180)).expand({-1, 3});
  for (const auto& bound : bounds) {
    SCOPED_TRACE(bound.name);
    const auto m = den::RglMaterial::load(rgl_file(bound.name));
    const auto a = m.eval(wi, wo), b = m.eval(wo, wi);
    auto relative = [&](const torch::Tensor& x, const torch::Tensor& y) {
      const auto mean = 0.5 * (x.abs() + y.abs());
      return to_vector(((x - y).abs() / mean).masked_select(inside & (mean > 0)));
    };
    const auto r = relative(a, b), r_cos = relative(a * cos_o, b * cos_i);
    const double median = quantile(r, 0.5), p90 = quantile(r, 0.9), median_cos = quantile(r_cos, 0.5);
    std::printf("[%s] reciprocity |f(i,o) - f(o,i)| / mean: median %.4f, p90 %.4f (f cos: median %.4f), n = %zu\n",
                bound.name.c_str(), median, p90, median_cos, r.size());
    EXPECT_GT(r.size(), 20000u);  // 26253 of the 60000 (pair, channel) values lie inside
    EXPECT_LT(median, bound.median);
    EXPECT_LT(p90, bound.p90);
    if (bound.name != "cc_ibiza_sunset") EXPECT_LT(median, 0.2 * median_cos);
  }
}

// 3. White furnace: the directional albedo, the integral of f cos(theta_o) over the hemisphere, per channel at
// six theta_i. The quadrature (midpoint rule in the VNDF's coordinates, 512^2 cells) is checked against 256^2:
// they agree within 1e-3 (measured: 2e-4), so its error is far below the 1 % allowed above 1. The 1 % is for
// the measurement: satin_rosaline at 75 degrees measures 0.996 / 1.005 / 0.973, a grazing albedo at the edge of
// 1. Below: the brightest channel above 0.2 (the darkest, cc_ibiza_sunset at normal incidence, is 0.25), and
// no channel below -0.03: cg_sunflower's blue is about 0 and slightly negative (-0.019), as its stored rgb is.
TEST(RglMaterial, ConservesEnergy) {
  REQUIRE_RGL();
  for (const auto& name : kMaterials) {
    const auto m = den::RglMaterial::load(rgl_file(name));
    for (double deg : {0.0, 15.0, 30.0, 45.0, 60.0, 75.0}) {
      SCOPED_TRACE(name + " theta_i " + std::to_string(deg));
      const auto coarse = furnace(m, deg * kPi / 180, 256), fine = furnace(m, deg * kPi / 180, 512);
      std::printf("[%s] theta_i %4.1f deg: albedo %.4f %.4f %.4f (256^2 grid: %.4f %.4f %.4f)\n", name.c_str(), deg,
                  fine[0], fine[1], fine[2], coarse[0], coarse[1], coarse[2]);
      for (int c = 0; c < 3; ++c) {
        EXPECT_NEAR(fine[c], coarse[c], 1e-3) << "channel " << c;
        EXPECT_LT(fine[c], 1.0 + 0.01) << "channel " << c;
        EXPECT_GT(fine[c], -0.03) << "channel " << c;
      }
      EXPECT_GT(*std::max_element(fine.begin(), fine.end()), 0.2);
    }
  }
}

// 4. ndf(): the table at its nodes theta_k = (pi/2) (k / (n - 1))^2, linear in u between them, and the
// normalisation: the integral of D(h) cos(theta_h) over the hemisphere.
TEST(RglMaterial, NdfMatchesItsTableAndIsNormalised) {
  REQUIRE_RGL();
  for (const auto& name : kMaterials) {
    SCOPED_TRACE(name);
    const auto m = den::RglMaterial::load(rgl_file(name));
    const auto table = m.ndf_table().select(0, 0);
    const int64_t n = table.size(0);
    const auto u = torch::arange(n, torch::kFloat64) / static_cast<double>(n - 1);
    const auto at_nodes = m.ndf((kPi / 2) * u * u);
    EXPECT_LT(((at_nodes - table).abs() / (table.abs().max())).max().item<double>(), 1e-12);
    // Halfway between nodes in u: the mean of the neighbours.
    const auto mid = (u.slice(0, 0, -1) + 0.5 / static_cast<double>(n - 1));
    const auto between = m.ndf((kPi / 2) * mid * mid);
    const auto mean = 0.5 * (table.slice(0, 0, -1) + table.slice(0, 1));
    EXPECT_LT(((between - mean).abs() / (table.abs().max())).max().item<double>(), 1e-12);

    // 2 pi int D(theta) cos sin dtheta, theta = (pi/2) u^2, dtheta = pi u du: midpoint rule in u.
    const int64_t q = 200000;
    const auto uq = (torch::arange(q, torch::kFloat64) + 0.5) / static_cast<double>(q);
    const auto th = (kPi / 2) * uq * uq;
    const double integral = (2 * kPi * m.ndf(th) * torch::cos(th) * torch::sin(th) * kPi * uq).sum().item<double>() /
                            static_cast<double>(q);
    std::printf("[%s] integral of D(h) cos(theta_h) dw_h = %.5f\n", name.c_str(), integral);
    // Measured: 1.0079 - 1.0086 for the four files, 0.8 % above the 1 their sigma(0) = 1 implies (the file's
    // normalisation used its own discretisation, not this interpolant). A table off by 2 % would fail.
    EXPECT_NEAR(integral, 1.0, 0.015);
  }
}

// eval gives the same bits on 1 and 2 threads (each point is computed alone); the evaluations per second on 2
// threads are printed, a measurement, not a claim.
TEST(RglMaterial, EvalIsTheSameAtAnyThreadCount) {
  REQUIRE_RGL();
  const auto m = den::RglMaterial::load(rgl_file("cg_sunflower"));
  const int64_t k = 1000000;
  const auto wi = hemisphere(k, 21), wo = hemisphere(k, 22);
  const int threads = at::get_num_threads();
  at::set_num_threads(1);
  const auto one = m.eval(wi.slice(0, 0, 100000), wo.slice(0, 0, 100000));
  at::set_num_threads(2);
  const auto start = std::chrono::steady_clock::now();
  const auto f = m.eval(wi, wo);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  at::set_num_threads(threads);
  const double rate = static_cast<double>(k) / seconds;
  std::printf("[cg_sunflower] %lld evaluations on 2 threads in %.3f s: %.3g per second\n", static_cast<long long>(k),
              seconds, rate);
  EXPECT_TRUE(torch::equal(one, f.slice(0, 0, 100000)));
}
