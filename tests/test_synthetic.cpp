// The synthetic capture generator (den/data/synthetic.h): shapes, conventions, determinism, and that the known
// answer (B_true, z_true) reproduces the pixels under the literal model of docs/design.md 3, evaluated independently
// of den in plain double arithmetic (tests/reference_brdf.h).
#include <gtest/gtest.h>

#include "reference_brdf.h"

#include <den/data/synthetic.h>

#include <array>
#include <cmath>
#include <cstdio>

namespace {
using den::Capture;
using den::SyntheticLayout;
using den::SynthMaterial;
using Ndf = den::AnalyticLobe::Ndf;
using den::SyntheticOptions;
using den::SyntheticRig;

// Small captures keep each test well under a second.
SyntheticOptions small(SyntheticRig rig) {
  return SyntheticOptions().rig(rig).resolution(24).n_points(400).m(16);
}

double max_abs(const torch::Tensor& t) { return t.abs().max().item<double>(); }

void expect_shape(const torch::Tensor& t, std::vector<int64_t> shape, const char* name) {
  ASSERT_TRUE(t.defined()) << name;
  EXPECT_EQ(t.sizes().vec(), shape) << name;
}

void expect_identical(const Capture& a, const Capture& b) {
  EXPECT_TRUE(torch::equal(a.obs.I, b.obs.I));
  EXPECT_TRUE(torch::equal(a.obs.P, b.obs.P));
  EXPECT_TRUE(torch::equal(a.obs.L, b.obs.L));
  EXPECT_TRUE(torch::equal(a.obs.M, b.obs.M));
  EXPECT_TRUE(torch::equal(a.B_true, b.B_true));
  EXPECT_TRUE(torch::equal(a.z_true, b.z_true));
  EXPECT_TRUE(torch::equal(a.normals, b.normals));
  EXPECT_TRUE(torch::equal(a.light_dirs, b.light_dirs));
}

double dot(const std::array<double, 3>& a, const std::array<double, 3>& b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

std::array<double, 3> row3(const torch::Tensor& t, int64_t r) {
  auto a = t.to(torch::kFloat64).contiguous();
  return {a[r][0].item<double>(), a[r][1].item<double>(), a[r][2].item<double>()};
}

std::array<double, 3> normalised(std::array<double, 3> v) {
  const double n = std::sqrt(dot(v, v));
  return {v[0] / n, v[1] / n, v[2] / n};
}

// The material's analytic lobe at the n_s sample angles, times k_s and the folded F0: the table B_true must hold.
std::vector<double> material_table(const SynthMaterial& mat, int n_s, double fold) {
  const double alpha = mat.lobe().alpha;
  auto lobe = [&](double theta) {
    return mat.lobe().ndf == Ndf::GGX ? den_ref::ggx(theta, alpha) : den_ref::beckmann(theta, alpha);
  };
  return den_ref::tabulate(n_s, lobe, fold * mat.lobe().k_s[0]);
}

// k_s of a table by the reference quadrature: Lambda at the normal (docs/design.md 3, Eq. 3).
double reference_ks(const std::vector<double>& D) { return den_ref::lambda_integral(D, 1.0); }
}  // namespace

TEST(Synthetic, DirectionalShapesAndConventions) {
  auto cap = den::make_synthetic_capture(SyntheticOptions());  // the defaults: 48 x 48, m = 40, n_c = 3, RGB
  const int64_t n_p = cap.obs.n_p(), m = 40, n_s = 90;
  EXPECT_GT(n_p, 1700);  // about pi 24^2 = 1810 pixel centres inside the disc
  expect_shape(cap.obs.I, {n_p, m, 3}, "I");
  expect_shape(cap.obs.P, {n_p, m, 4}, "P");
  expect_shape(cap.obs.L, {n_p, m, 3}, "L");
  expect_shape(cap.obs.M, {n_p, m}, "M");
  expect_shape(cap.B_true, {n_s + 1, 3, 3}, "B_true");
  expect_shape(cap.z_true, {n_p, 3}, "z_true");
  EXPECT_EQ(cap.f0, static_cast<double>(0.04f));  // the first material's F0, in the capture's dtype
  expect_shape(cap.normals, {n_p, 3}, "normals");
  expect_shape(cap.pixel_index, {n_p}, "pixel_index");
  expect_shape(cap.light_dirs, {m, 3}, "light_dirs");
  for (const auto* t : {&cap.obs.I, &cap.obs.P, &cap.obs.L, &cap.B_true, &cap.z_true, &cap.normals,
                        &cap.light_dirs})
    EXPECT_EQ(t->scalar_type(), torch::kFloat32);
  EXPECT_EQ(cap.obs.M.scalar_type(), torch::kBool);
  EXPECT_EQ(cap.pixel_index.scalar_type(), torch::kInt64);
  EXPECT_EQ(cap.height, 48);
  EXPECT_EQ(cap.width, 48);
  EXPECT_FALSE(cap.brdf.colocated());
  EXPECT_TRUE(cap.brdf.fresnel());
  EXPECT_NO_THROW(den::validate(cap.obs, "directional"));

  // Pixel index <-> normal: x right, y up (row 0 at the top), z towards the camera.
  auto row = cap.pixel_index.div(cap.width, "floor").to(torch::kFloat64);
  auto col = cap.pixel_index.remainder(cap.width).to(torch::kFloat64);
  auto n = cap.normals.to(torch::kFloat64);
  EXPECT_LT(max_abs(n.select(1, 0) - ((col + 0.5) * (2.0 / 48) - 1.0)), 1e-6);
  EXPECT_LT(max_abs(n.select(1, 1) - (1.0 - (row + 0.5) * (2.0 / 48))), 1e-6);
  EXPECT_TRUE((n.select(1, 2) > 0).all().item<bool>());
  EXPECT_LT(max_abs(n.norm(2, 1) - 1.0), 1e-6);
  EXPECT_TRUE((cap.pixel_index.slice(0, 1) > cap.pixel_index.slice(0, 0, -1)).all().item<bool>());

  // Orthographic view o = (0, 0, 1): o.n = n_z; lights within 55 degrees of it; i.h = |i + o| / 2.
  auto l = cap.light_dirs.to(torch::kFloat64);
  EXPECT_LT(max_abs(cap.obs.P.select(2, 1).to(torch::kFloat64) - n.select(1, 2).unsqueeze(1)), 1e-6);
  EXPECT_TRUE((l.select(1, 2) >= std::cos(55.0 * M_PI / 180.0) - 1e-9).all().item<bool>());
  EXPECT_LT(max_abs(cap.obs.P.select(2, 0).to(torch::kFloat64) - n.mm(l.t())), 1e-6);
  EXPECT_LT(max_abs(cap.obs.P.select(2, 3).to(torch::kFloat64) - torch::sqrt((1.0 + l.select(1, 2)) / 2.0)), 1e-6);
  EXPECT_LT(max_abs(cap.obs.L - 1.0), 1e-12);  // unit-intensity lights

  // The default materials show highlights above the diffuse level while staying below 1.
  auto valid = cap.obs.I.masked_select(cap.obs.M.unsqueeze(-1).expand_as(cap.obs.I));
  EXPECT_LT(valid.max().item<double>(), 1.0);
  EXPECT_GT(valid.max().item<double>(), 0.6);  // the brightest diffuse value is 0.8 / pi = 0.25
}

TEST(Synthetic, ColocatedShapesAndConventions) {
  auto opt = SyntheticOptions().rig(SyntheticRig::Colocated).n_points(600).m(24);
  auto cap = den::make_synthetic_capture(opt);
  const int64_t n_p = 600, m = 24;
  expect_shape(cap.obs.I, {n_p, m, 3}, "I");
  expect_shape(cap.obs.P, {n_p, m, 1}, "P");
  expect_shape(cap.obs.L, {n_p, m, 3}, "L");
  expect_shape(cap.obs.M, {n_p, m}, "M");
  expect_shape(cap.B_true, {91, 3, 3}, "B_true");
  expect_shape(cap.z_true, {n_p, 3}, "z_true");
  expect_shape(cap.normals, {n_p, 3}, "normals");
  expect_shape(cap.light_dirs, {m, 3}, "light_dirs");
  EXPECT_TRUE(cap.brdf.colocated());
  EXPECT_FALSE(cap.brdf.fresnel());
  EXPECT_EQ(cap.height, 0);
  EXPECT_EQ(cap.width, 0);
  EXPECT_TRUE((cap.pixel_index == -1).all().item<bool>());
  EXPECT_NO_THROW(den::validate(cap.obs, "colocated"));
  EXPECT_NO_THROW(den::prepare(cap.obs, cap.brdf, "colocated"));

  // i.n from the geometry: camera at 3 * dir, unit sphere; L = (3 - 1)^2 / r^2 <= 1.
  auto n = cap.normals.to(torch::kFloat64);
  auto v = (3.0 * cap.light_dirs.to(torch::kFloat64)).unsqueeze(0) - n.unsqueeze(1);
  auto r = v.norm(2, -1);
  EXPECT_LT(max_abs(cap.obs.P.select(2, 0).to(torch::kFloat64) - (v * n.unsqueeze(1)).sum(-1) / r), 1e-6);
  EXPECT_LT(max_abs(cap.obs.L.select(2, 0).to(torch::kFloat64) - 4.0 / (r * r)), 1e-6);
  EXPECT_LE(cap.obs.L.max().item<double>(), 1.0 + 1e-6);
  // A convex sphere: about (1 - 1/3) / 2 of the observations face the camera.
  const double frac = cap.obs.M.to(torch::kFloat64).mean().item<double>();
  EXPECT_NEAR(frac, 1.0 / 3.0, 0.03);

  // i = o: F = F0 everywhere, folded into the table (the model has no Fresnel here).
  for (int64_t c = 0; c < 3; ++c) {
    auto col = cap.B_true.narrow(0, 0, 90).select(1, c).select(1, 0).to(torch::kFloat64).contiguous();
    const double ks = reference_ks(std::vector<double>(col.data_ptr<double>(), col.data_ptr<double>() + 90));
    EXPECT_NEAR(ks / (0.04 * cap.materials[c].lobe().k_s[0]), 1.0, 1.5e-3) << "basis " << c;
  }
}

TEST(Synthetic, Float64AndGrey) {
  for (auto rig : {SyntheticRig::Directional, SyntheticRig::Colocated}) {
    auto cap = den::make_synthetic_capture(small(rig).dtype(torch::kFloat64).channels(1).noise_sigma(0.01));
    for (const auto* t : {&cap.obs.I, &cap.obs.P, &cap.obs.L, &cap.B_true, &cap.z_true, &cap.normals,
                          &cap.light_dirs})
      EXPECT_EQ(t->scalar_type(), torch::kFloat64);
    EXPECT_EQ(cap.obs.channels(), 1);
    EXPECT_EQ(cap.B_true.size(2), 1);
    EXPECT_NO_THROW(den::validate(cap.obs, "float64 grey"));
    for (int64_t c = 0; c < 3; ++c) {
      const auto& kd = cap.materials[c].lobe().k_d;
      EXPECT_NEAR(cap.B_true[90][c][0].item<double>(), (kd[0] + kd[1] + kd[2]) / 3.0, 1e-12);
    }
  }
}

TEST(Synthetic, Deterministic) {
  for (auto rig : {SyntheticRig::Directional, SyntheticRig::Colocated}) {
    auto opt = small(rig).noise_sigma(0.01).seed(7);
    auto a = den::make_synthetic_capture(opt);
    auto b = den::make_synthetic_capture(opt);
    expect_identical(a, b);
    auto c = den::make_synthetic_capture(small(rig).noise_sigma(0.01).seed(8));
    EXPECT_FALSE(torch::equal(a.obs.I, c.obs.I));
    EXPECT_TRUE(torch::equal(a.B_true, c.B_true));  // the seed moves the noise only
    // Without noise the seed is irrelevant.
    expect_identical(den::make_synthetic_capture(small(rig).seed(1)), den::make_synthetic_capture(small(rig).seed(2)));
  }
}

TEST(Synthetic, WeightsOnSimplex) {
  for (auto rig : {SyntheticRig::Directional, SyntheticRig::Colocated})
    for (auto layout : {SyntheticLayout::Regions, SyntheticLayout::Blend})
      for (int64_t n_c : {1, 3, 5}) {
        auto z = den::make_synthetic_capture(small(rig).layout(layout).n_c(n_c)).z_true.to(torch::kFloat64);
        EXPECT_EQ(z.size(1), n_c);
        EXPECT_TRUE((z >= 0).all().item<bool>());
        EXPECT_LT(max_abs(z.sum(1) - 1.0), 1e-6);
        // Every basis is used somewhere.
        EXPECT_TRUE((std::get<0>(z.max(0)) > 0.5).all().item<bool>()) << "n_c " << n_c;
      }
}

TEST(Synthetic, RegionsOneHotBlendSmooth) {
  for (auto rig : {SyntheticRig::Directional, SyntheticRig::Colocated}) {
    auto z = den::make_synthetic_capture(small(rig).n_c(4)).z_true;
    EXPECT_TRUE(((z == 0) | (z == 1)).all().item<bool>());
    EXPECT_TRUE(((z == 1).sum(1) == 1).all().item<bool>());
    auto zb = den::make_synthetic_capture(small(rig).n_c(4).layout(SyntheticLayout::Blend)).z_true;
    EXPECT_TRUE((zb > 0).all().item<bool>());  // softmax: strictly positive
    EXPECT_TRUE((zb < 1).all().item<bool>());
  }
  // Blend in the image: neighbouring pixels (1/12 of the radius apart) change weight by little.
  auto cap = den::make_synthetic_capture(small(SyntheticRig::Directional).layout(SyntheticLayout::Blend));
  auto z = cap.z_true.to(torch::kFloat64);
  auto row = cap.pixel_index.div(cap.width, "floor");
  // Next column of the same row (the disc's right edge in one row and left edge in the next are 1 apart too).
  auto adjacent = ((cap.pixel_index.slice(0, 1) - cap.pixel_index.slice(0, 0, -1)) == 1) &
                  (row.slice(0, 1) == row.slice(0, 0, -1));
  auto step = (z.slice(0, 1) - z.slice(0, 0, -1)).abs().max(1);
  EXPECT_LT(std::get<0>(step).masked_select(adjacent).max().item<double>(), 0.25);
}

TEST(Synthetic, MaskedObservationsAreZero) {
  for (auto rig : {SyntheticRig::Directional, SyntheticRig::Colocated}) {
    auto cap = den::make_synthetic_capture(small(rig).noise_sigma(0.02).bits(8).seed(3));
    auto P = cap.obs.P;
    auto expected = (P.select(2, 0) > 0) & (rig == SyntheticRig::Colocated ? P.select(2, 0) > 0 : P.select(2, 1) > 0);
    EXPECT_TRUE(torch::equal(cap.obs.M, expected));
    auto masked = ~cap.obs.M;
    ASSERT_GT(masked.sum().item<int64_t>(), 0);  // both rigs have back-lit or back-facing observations
    EXPECT_EQ(max_abs(cap.obs.I.masked_select(masked.unsqueeze(-1).expand_as(cap.obs.I))), 0.0);
  }
}

// The literal model of docs/design.md 3 for one observation, written out here from the geometry (normal, light and
// view directions) and the materials, not through den::eval_bases / den::render:
//   I = sum_c z_c [k_d,c / pi + D_c(theta_h) S_c(i) S_c(o) F(i.h) / (4 (i.n)(o.n))] L (i.n),
// D_c the material's analytic lobe tabulated and interpolated here, S_c the reference quadrature's shadowing,
// z from the documented Blend layout, F Schlick's (directional rig) or folded into the table (co-located rig).
// Noise-free, unquantised float64 captures: the generator's only error is its quadrature's, measured here at
// most 6e-9 relative per pixel (den's A at the rim kink: see test_shadow_regulariser.cpp). Asserted: 1e-7
// relative to the pixel; a wrong term (a missing S, F or 1/4, a cosine too many) moves a highlight pixel by
// tens of percent.
TEST(Synthetic, PixelsFollowTheLiteralModel) {
  constexpr int kNs = 90, kNt = 64;
  for (auto rig : {SyntheticRig::Directional, SyntheticRig::Colocated}) {
    const bool colocated = rig == SyntheticRig::Colocated;
    SCOPED_TRACE(colocated ? "co-located" : "directional");
    const auto opt = small(rig).dtype(torch::kFloat64).layout(SyntheticLayout::Blend);
    auto cap = den::make_synthetic_capture(opt);
    ASSERT_EQ(cap.brdf.n_s(), kNs);
    ASSERT_EQ(cap.brdf.n_t(), kNt);
    const int64_t n_c = 3, n_p = cap.obs.n_p(), m = cap.obs.m();
    const auto mats = den::default_synthetic_materials(n_c);
    const double f0 = 0.04;  // the default materials' documented F0
    const double fold = colocated ? f0 : 1.0;  // i = o: F = F0, folded into the table

    std::vector<std::vector<double>> tables;
    std::vector<den_ref::Shadowing> shadow;
    for (int64_t c = 0; c < n_c; ++c) {
      tables.push_back(material_table(mats[c], kNs, fold));
      shadow.emplace_back(tables.back(), kNt);
      for (int64_t ch = 0; ch < 3; ++ch) {
        for (int k = 0; k < kNs; ++k)
          ASSERT_NEAR(cap.B_true[k][c][ch].item<double>(), tables[c][k], 1e-10 * std::abs(tables[c][k]))
              << "basis " << c << " sample " << k;
        EXPECT_EQ(cap.B_true[kNs][c][ch].item<double>(), mats[c].lobe().k_d[ch]);
      }
    }
    // The Blend layout: z = softmax_c(4 n . d_c), d_c at the centre of sector c of the azimuth.
    auto z_of = [&](const std::array<double, 3>& n) {
      std::array<double, 3> z{};
      double sum = 0.0;
      for (int64_t c = 0; c < n_c; ++c) {
        const double centre = -M_PI + (c + 0.5) * 2.0 * M_PI / n_c;
        z[c] = std::exp(4.0 * (n[0] * std::cos(centre) + n[1] * std::sin(centre)));
        sum += z[c];
      }
      for (auto& v : z) v /= sum;
      return z;
    };

    // Observations: the brightest pixel (a highlight) and a spread of others, valid ones only.
    std::vector<std::pair<int64_t, int64_t>> picks;
    {
      auto flat = cap.obs.I.sum(-1).reshape({-1}).argmax().item<int64_t>();
      picks.push_back({flat / m, flat % m});
      for (int64_t k = 0; k < 12; ++k) {
        const int64_t p = (k * 37 + 5) % n_p;
        for (int64_t dj = 0; dj < m; ++dj) {
          const int64_t j = (k * 5 + dj) % m;
          if (cap.obs.M[p][j].item<bool>()) {
            picks.push_back({p, j});
            break;
          }
        }
      }
    }
    ASSERT_GE(picks.size(), 10u);
    double worst = 0.0, max_specular_share = 0.0;
    for (auto [p, j] : picks) {
      const auto n = row3(cap.normals, p), dir = row3(cap.light_dirs, j);
      std::array<double, 3> i, o;
      double L;
      if (colocated) {  // camera and flash at 3 dir (camera_distance 3); I0 = (3 - 1)^2 for unit intensity
        const std::array<double, 3> v = {3.0 * dir[0] - n[0], 3.0 * dir[1] - n[1], 3.0 * dir[2] - n[2]};
        i = o = normalised(v);
        L = 4.0 / dot(v, v);
      } else {  // directional, unit irradiance, orthographic view down -z
        i = dir;
        o = {0.0, 0.0, 1.0};
        L = 1.0;
      }
      const auto h = normalised({i[0] + o[0], i[1] + o[1], i[2] + o[2]});
      const double cos_i = dot(n, i), cos_o = dot(n, o), theta_h = std::acos(std::min(dot(n, h), 1.0));
      ASSERT_GT(cos_i, 0.0);
      ASSERT_GT(cos_o, 0.0);
      const double F = colocated ? 1.0 : f0 + (1.0 - f0) * std::pow(1.0 - dot(i, h), 5.0);
      const auto z = z_of(n);
      for (int64_t c = 0; c < n_c; ++c) ASSERT_NEAR(cap.z_true[p][c].item<double>(), z[c], 1e-12);
      for (int64_t ch = 0; ch < 3; ++ch) {
        double pixel = 0.0, specular = 0.0;
        for (int64_t c = 0; c < n_c; ++c) {
          const double spec = den_ref::ndf_at(tables[c], theta_h) * shadow[c].S(cos_i) * shadow[c].S(cos_o) * F /
                              (4.0 * cos_i * cos_o);
          pixel += z[c] * (mats[c].lobe().k_d[ch] / M_PI + spec) * L * cos_i;
          specular += z[c] * spec * L * cos_i;
        }
        const double got = cap.obs.I[p][j][ch].item<double>();
        ASSERT_GT(pixel, 0.0);
        worst = std::max(worst, std::abs(got / pixel - 1.0));
        max_specular_share = std::max(max_specular_share, specular / pixel);
        EXPECT_NEAR(got, pixel, 1e-7 * pixel) << "point " << p << " image " << j << " channel " << ch;
      }
    }
    std::printf("[ measured ] %s: max |I / literal - 1| = %.2g over %zu observations; largest specular share %.2f\n",
                colocated ? "co-located" : "directional", worst, picks.size(), max_specular_share);
    // The comparison covers the specular term, not only the diffuse one.
    EXPECT_GT(max_specular_share, 0.5);
  }
}

TEST(Synthetic, QuantisationOnGrid) {
  for (auto rig : {SyntheticRig::Directional, SyntheticRig::Colocated}) {
    // The same seed draws the same noise: bits = 0 is the unquantised (and unclipped) version.
    auto opt = small(rig).noise_sigma(0.01).seed(5);
    auto raw = den::make_synthetic_capture(opt).obs.I.to(torch::kFloat64);
    auto q8 = den::make_synthetic_capture(opt.bits(8)).obs.I.to(torch::kFloat64);
    auto code = q8 * 255.0;
    // float32 holds k / 255 to ~3e-8 relative: within 1e-4 of a code.
    EXPECT_LT(max_abs(code - code.round()), 1e-4);
    EXPECT_GE(q8.min().item<double>(), 0.0);
    EXPECT_LE(q8.max().item<double>(), 1.0);
    auto inside = (raw >= 0) & (raw <= 1);
    EXPECT_LE(max_abs((q8 - raw).masked_select(inside)), 0.5 / 255.0 + 1e-6);
    // Clipped values sit at the ends of the range (noise pushes dark pixels below 0).
    ASSERT_GT((raw < 0).sum().item<int64_t>(), 0);
    EXPECT_EQ(max_abs(q8.masked_select(raw < 0)), 0.0);
    if ((raw > 1).any().item<bool>()) EXPECT_EQ(q8.masked_select(raw > 1).min().item<double>(), 1.0);
    auto q16 = den::make_synthetic_capture(opt.bits(16).dtype(torch::kFloat64)).obs.I * 65535.0;
    EXPECT_LT(max_abs(q16 - q16.round()), 1e-6);
  }
}

// Measured |k_s(table) / k_s - 1| at n_s = 90, k_s(table) by the reference quadrature of the table's interpolant
// (linear in u; it overestimates, the error is positive and shrinks with alpha):
//   Beckmann alpha 0.05 3.4e-3, 0.10 1.7e-3, 0.15 1.10e-3, 0.2 8.0e-4, 0.3 4.8e-4, 0.5 2.0e-4, 0.8 3e-6;
//   GGX      alpha 0.05 3.0e-3, 0.10 1.5e-3, 0.15 9.4e-4, 0.2 6.7e-4, 0.3 3.9e-4, 0.5 1.4e-4, 0.8 1.8e-5.
// Tolerance for alpha >= 0.15: 1.5e-3.
TEST(Synthetic, TabulatedSpecularScale) {
  constexpr double kTolerance = 1.5e-3;
  for (auto lobe : {Ndf::Beckmann, Ndf::GGX})
    for (double alpha : {0.15, 0.2, 0.3, 0.5, 0.8}) {
      const auto mat = den::synthetic_material(lobe, alpha, 2.5, {{0.0, 0.0, 0.0}});
      auto table = den::tabulate_material(mat, 90).select(1, 0).contiguous();
      const double ks = reference_ks(std::vector<double>(table.data_ptr<double>(), table.data_ptr<double>() + 90));
      EXPECT_NEAR(ks / 2.5, 1.0, kTolerance) << "alpha " << alpha;
    }
  // The capture's B_true carries the same tables, in every colour.
  auto cap = den::make_synthetic_capture(small(SyntheticRig::Directional).dtype(torch::kFloat64).n_c(6));
  for (int64_t c = 0; c < 6; ++c) {
    const auto& mat = cap.materials[c];
    auto col = cap.B_true.narrow(0, 0, 90).select(1, c).contiguous();  // [90, 3]
    auto D0 = col.select(1, 0).contiguous();
    const double ks = reference_ks(std::vector<double>(D0.data_ptr<double>(), D0.data_ptr<double>() + 90));
    if (mat.lobe().alpha >= 0.15) EXPECT_NEAR(ks / mat.lobe().k_s[0], 1.0, kTolerance) << "basis " << c;
    EXPECT_TRUE(torch::equal(col, D0.unsqueeze(1).expand({90, 3}))) << "basis " << c << ": colours differ";
  }
}

TEST(Synthetic, DefaultMaterials) {
  auto mats = den::default_synthetic_materials(3);
  ASSERT_EQ(mats.size(), 3u);
  EXPECT_EQ(mats[0].lobe().ndf, Ndf::Beckmann);
  EXPECT_DOUBLE_EQ(mats[0].lobe().alpha, 0.15);
  EXPECT_EQ(mats[1].lobe().ndf, Ndf::GGX);
  EXPECT_DOUBLE_EQ(mats[1].lobe().alpha, 0.3);
  EXPECT_DOUBLE_EQ(mats[2].lobe().alpha, 0.5);
  auto more = den::default_synthetic_materials(8);
  ASSERT_EQ(more.size(), 8u);
  for (size_t c = 0; c < 3; ++c) EXPECT_DOUBLE_EQ(more[c].lobe().alpha, mats[c].lobe().alpha);
  for (const auto& m : more) {
    EXPECT_GT(m.lobe().alpha, 0.0);
    EXPECT_GT(m.lobe().k_s[0], 0.0);
    EXPECT_DOUBLE_EQ(m.lobe().f0, 0.04);
  }
  // Given materials are used in order.
  const auto a = den::synthetic_material(Ndf::GGX, 0.2, 1.0, {{0.1, 0.2, 0.3}});
  auto cap = den::make_synthetic_capture(small(SyntheticRig::Directional).n_c(1).materials({a}));
  EXPECT_NEAR(cap.B_true[90][0][2].item<double>(), 0.3, 1e-7);
}

TEST(Synthetic, RejectsInvalidOptions) {
  auto bad = [](const SyntheticOptions& o) { EXPECT_THROW(den::make_synthetic_capture(o), c10::Error); };
  const auto d = small(SyntheticRig::Directional);
  const auto c = small(SyntheticRig::Colocated);
  bad(SyntheticOptions(d).m(0));
  bad(SyntheticOptions(d).resolution(3));
  bad(SyntheticOptions(c).n_points(0));
  bad(SyntheticOptions(d).n_c(0));
  bad(SyntheticOptions(d).n_c(2).materials({SynthMaterial{}}));
  bad(SyntheticOptions(d).bits(12));
  bad(SyntheticOptions(d).channels(2));
  bad(SyntheticOptions(d).dtype(torch::kInt32));
  bad(SyntheticOptions(d).noise_sigma(-0.1));
  bad(SyntheticOptions(d).max_light_angle(90.0));
  bad(SyntheticOptions(c).camera_distance(1.0));
  bad(SyntheticOptions(d).intensity(0.0));
  EXPECT_THROW(den::default_synthetic_materials(3, 1.5), c10::Error);  // F0 outside [0, 1]
  EXPECT_THROW(den::synthetic_material(Ndf::GGX, 0.0, 1.0, {}), c10::Error);
  EXPECT_THROW(den::synthetic_material(Ndf::GGX, 0.3, -1.0, {}), c10::Error);
  bad(SyntheticOptions(d).brdf(den::BrdfOptions().n_s(1)));
  // The message names the option.
  try {
    den::make_synthetic_capture(SyntheticOptions(d).bits(12));
  } catch (const c10::Error& e) {
    EXPECT_NE(std::string(e.what()).find("SyntheticOptions::bits"), std::string::npos);
  }
}
