// Normal integration into a height field (den/scene/height_field.h): analytic surfaces whose normals are
// sampled at pixel centres (a hemisphere on a plane, a ramped step, a tilted plane on a non-convex mask and a
// second component), a band of inconsistent normals between two plateaus for the robust reweighting, the mesh's
// triangles and vertices, and bad input.
#include <den/scene/height_field.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <string>
#include <vector>

namespace {

constexpr double kPi = 3.14159265358979323846;

/// Points of an h x w image in row-major order with their normals and true heights.
struct Samples {
  int64_t h = 0, w = 0;
  std::vector<int64_t> pixel, row, col;
  std::vector<double> normal, truth;  // [n, 3], [n]

  torch::Tensor normals() const {
    return torch::tensor(normal, torch::kFloat64).reshape({static_cast<int64_t>(pixel.size()), 3});
  }
  torch::Tensor pixels() const { return torch::tensor(pixel, torch::kInt64); }
  den::HeightField integrate(const den::NormalIntegrationOptions& o = {}) const {
    return den::integrate_normals(normals(), pixels(), h, w, o);
  }
};

/// `sample(r, c, n, z)` fills the unit normal n and true height z of pixel (r, c) and returns whether it is in
/// the point set.
Samples make_samples(int64_t h, int64_t w, const std::function<bool(int64_t, int64_t, double*, double&)>& sample) {
  Samples s;
  s.h = h, s.w = w;
  for (int64_t r = 0; r < h; ++r)
    for (int64_t c = 0; c < w; ++c) {
      double n[3] = {0, 0, 1}, z = 0;
      if (!sample(r, c, n, z)) continue;
      const double len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
      s.pixel.push_back(r * w + c), s.row.push_back(r), s.col.push_back(c);
      for (double v : n) s.normal.push_back(v / len);
      s.truth.push_back(z);
    }
  return s;
}

std::vector<double> to_vector(const torch::Tensor& t) {
  torch::Tensor d = t.to(torch::kFloat64).contiguous();
  return std::vector<double>(d.data_ptr<double>(), d.data_ptr<double>() + d.numel());
}

struct ErrorStats {
  double rms = 0, max = 0;
};

/// RMS and max of |z - truth - mean(z - truth)| over the points where `use` holds.
ErrorStats errors(
    const std::vector<double>& z, const std::vector<double>& truth,
    const std::function<bool(size_t)>& use = [](size_t) { return true; }) {
  double mean = 0, count = 0;
  for (size_t i = 0; i < z.size(); ++i)
    if (use(i)) mean += z[i] - truth[i], count += 1;
  mean /= count;
  ErrorStats e;
  for (size_t i = 0; i < z.size(); ++i)
    if (use(i)) {
      const double d = std::abs(z[i] - truth[i] - mean);
      e.rms += d * d, e.max = std::max(e.max, d);
    }
  e.rms = std::sqrt(e.rms / count);
  return e;
}

/// Mean and max deviation from it of z over the points where `use` holds.
std::pair<double, double> mean_and_max_deviation(const std::vector<double>& z, const std::function<bool(size_t)>& use) {
  double mean = 0, count = 0, dev = 0;
  for (size_t i = 0; i < z.size(); ++i)
    if (use(i)) mean += z[i], count += 1;
  mean /= count;
  for (size_t i = 0; i < z.size(); ++i)
    if (use(i)) dev = std::max(dev, std::abs(z[i] - mean));
  return {mean, dev};
}

// A hemisphere of radius 30 px centred on a 96 x 96 plane z = 0, normals (x, y, z) / R at pixel centres.
// Measured (default options): RMS error 0.75 px, max 1.93 px (just inside the rim), apex 28.42 px above the
// plane's mean for 29.99 (-5.2 %); the sphere alone, after removing its own mean difference, RMS 0.16 px; the
// plane's max deviation from flat 0.74 px (next to the rim). So the shape of each part is right and the error is
// the step between them: the rim is a crease where the surface meets the plane vertically, and the target of
// an edge across it (the mean of the inner pixel's slope d / z and the plane's 0) and of the edges just inside
// (the trapezoid rule on a slope that grows without bound) are far from the true differences; the robust
// reweighting discounts those edges (weights down to 0.08) but they are all the two parts share. The min_nz
// clamp (slope <= 1 / min_nz = 20) does not bite at these pixel centres: the steepest, at d = 29.84, has
// n_z = 0.10 (slope 9.7); with min_nz = 0.2 (slope <= 5) it cuts the rim's slopes and the apex drops to -9.8 %,
// which the test checks too. The bounds are a bit above the measured values.
TEST(HeightField, HemisphereOnPlane) {
  constexpr double kR = 30, kC = 48;
  const Samples s = make_samples(96, 96, [&](int64_t r, int64_t c, double* n, double& z) {
    const double x = c + 0.5 - kC, y = kC - (r + 0.5), d2 = x * x + y * y;
    if (d2 < kR * kR) z = std::sqrt(kR * kR - d2), n[0] = x, n[1] = y, n[2] = z;
    return true;
  });
  auto on_plane = [&](size_t i) { return s.truth[i] == 0; };
  auto apex_of = [&](const std::vector<double>& z) {
    return *std::max_element(z.begin(), z.end()) - mean_and_max_deviation(z, on_plane).first;
  };
  const den::HeightField f = s.integrate();
  ASSERT_EQ(f.z.scalar_type(), torch::kFloat64);
  ASSERT_EQ(f.z.size(0), 96 * 96);
  const std::vector<double> z = to_vector(f.z);
  const ErrorStats e = errors(z, s.truth);
  EXPECT_LT(e.rms, 0.85);
  EXPECT_LT(e.max, 2.2);
  const double true_apex = std::sqrt(kR * kR - 0.5), apex = apex_of(z);
  EXPECT_NEAR(apex / true_apex, 1.0, 0.065);
  EXPECT_LT(errors(z, s.truth, [&](size_t i) { return !on_plane(i); }).rms, 0.2);
  EXPECT_LT(mean_and_max_deviation(z, on_plane).second, 0.9);
  EXPECT_NEAR(f.z.sum().item<double>(), 0.0, 1e-8);
  const double clamped_apex = apex_of(to_vector(s.integrate(den::NormalIntegrationOptions().min_nz(0.2)).z));
  EXPECT_LT(clamped_apex, apex - 0.5);
  // float32 normals give the same heights up to their rounding (measured max difference 4e-7 px).
  const den::HeightField f32 = den::integrate_normals(s.normals().to(torch::kFloat32), s.pixels(), s.h, s.w);
  EXPECT_LT((f32.z - f.z).abs().max().item<double>(), 1e-5);
}

// A plane z = 0, a ramp at 75 degrees 4 px wide (pixels 30..33 along the step direction, slope tan 75 = 3.73)
// and a plateau at z = 4 tan 75 = 14.93, both along columns (z rising to the right) and along rows (rising
// downwards: n_y > 0). All lines across the step are alike, so the gradient field is curl-free and the
// integration follows the targets exactly; the mean-of-two-slopes targets of a ramp starting and ending at pixel
// boundaries sum to the true step, and give the heights at the ramp's pixel centres too. Measured: step error
// 2e-9 px, flat parts' and all heights' max deviation 2e-8 px (the solver's tolerance).
TEST(HeightField, RampedStep) {
  const double t = std::tan(75 * kPi / 180), sin75 = std::sin(75 * kPi / 180), cos75 = std::cos(75 * kPi / 180);
  for (bool along_rows : {false, true}) {
    const Samples s = make_samples(40, 64, [&](int64_t r, int64_t c, double* n, double& z) {
      const int64_t k = along_rows ? r : c;  // pixel index along the step
      const double x = k + 0.5;
      z = std::clamp(x - 30, 0.0, 4.0) * t;
      if (k >= 30 && k < 34) n[along_rows ? 1 : 0] = along_rows ? sin75 : -sin75, n[2] = cos75;
      return true;
    });
    const den::HeightField f = s.integrate();
    const std::vector<double> z = to_vector(f.z);
    auto k_of = [&](size_t i) { return along_rows ? s.row[i] : s.col[i]; };
    const auto low = mean_and_max_deviation(z, [&](size_t i) { return k_of(i) < 30; });
    const auto high = mean_and_max_deviation(z, [&](size_t i) { return k_of(i) >= 34; });
    const ErrorStats e = errors(z, s.truth);
    EXPECT_NEAR(high.first - low.first, 4 * t, 1e-6) << "along_rows " << along_rows;
    EXPECT_LT(low.second, 1e-6) << "along_rows " << along_rows;
    EXPECT_LT(high.second, 1e-6) << "along_rows " << along_rows;
    EXPECT_LT(e.max, 1e-6) << "along_rows " << along_rows;
  }
}

// Two plateaus (normals (0, 0, 1)) on a 48 x 64 grid, columns 0..27 and 32..63, joined by a band of columns
// 28..31 whose normals are tilted 85 degrees along x, to +x on even rows and to -x on odd rows: each row's band
// claims a step of +-46 px that its neighbours deny, which no surface satisfies. Plain least squares spreads the
// inconsistency into the plateaus next to the band; the Cauchy reweighting discounts the inconsistent edges and
// keeps both plateaus flat. Measured max deviation inside a plateau (both sides alike, largest at the column next
// to the band): least squares 4.2 px (still 0.76 px eight columns away), robust 0.35 px (0.09 px with 20 passes:
// the reweighting converges slowly, and what is left is the Cauchy weight's residual pull of the band's edges);
// the smallest robust weight 0.006.
TEST(HeightField, RobustAcrossInconsistentBand) {
  const double s85 = std::sin(85 * kPi / 180), c85 = std::cos(85 * kPi / 180);
  const Samples s = make_samples(48, 64, [&](int64_t r, int64_t c, double* n, double&) {
    if (c >= 28 && c < 32) n[0] = r % 2 ? -s85 : s85, n[2] = c85;
    return true;
  });
  auto left = [&](size_t i) { return s.col[i] < 28; };
  auto right = [&](size_t i) { return s.col[i] >= 32; };
  const std::vector<double> z_ls = to_vector(s.integrate(den::NormalIntegrationOptions().reweight_iterations(0)).z);
  const den::HeightField robust = s.integrate();
  const std::vector<double> z_rb = to_vector(robust.z);
  const double ls_left = mean_and_max_deviation(z_ls, left).second,
               ls_right = mean_and_max_deviation(z_ls, right).second;
  const double rb_left = mean_and_max_deviation(z_rb, left).second,
               rb_right = mean_and_max_deviation(z_rb, right).second;
  EXPECT_GT(ls_left, 3.5);
  EXPECT_GT(ls_right, 3.5);
  EXPECT_LT(rb_left, 0.4);
  EXPECT_LT(rb_right, 0.4);
  // The robust weights are low on the band's edges and ~1 inside the plateaus.
  const std::vector<double> w = to_vector(robust.edge_weight);
  ASSERT_EQ(static_cast<int64_t>(w.size()), 48 * 63 + 47 * 64);
  EXPECT_LT(*std::min_element(w.begin(), w.end()), 0.1);
}

// z = a x + b y with x = col + 0.5, y = -(row + 0.5): an L-shaped (non-convex) component and a disconnected
// rectangle with another plane. Every target is exact and the field curl-free, so each component integrates to
// its plane up to the solver's tolerance (measured max error 1.2e-9 px) and each has mean 0 (measured 1e-16).
TEST(HeightField, TiltedPlaneOnLShapeAndTwoComponents) {
  auto in_l = [](int64_t r, int64_t c) { return c < 10 || r >= 22; };
  auto in_block = [](int64_t r, int64_t c) { return r >= 2 && r < 10 && c >= 20 && c < 30; };
  const Samples s = make_samples(32, 32, [&](int64_t r, int64_t c, double* n, double& z) {
    const double a = in_l(r, c) ? 0.3 : -0.5, b = in_l(r, c) ? -0.2 : 0.4;
    const double x = c + 0.5, y = -(r + 0.5);
    z = a * x + b * y, n[0] = -a, n[1] = -b, n[2] = 1;
    return in_l(r, c) || in_block(r, c);
  });
  const den::HeightField f = s.integrate();
  const std::vector<double> z = to_vector(f.z);
  for (bool l : {true, false}) {
    auto use = [&](size_t i) { return in_l(s.row[i], s.col[i]) == l; };
    const ErrorStats e = errors(z, s.truth, use);
    double mean = 0, count = 0;
    for (size_t i = 0; i < z.size(); ++i)
      if (use(i)) mean += z[i], count += 1;
    EXPECT_LT(e.max, 1e-6) << (l ? "L shape" : "rectangle");
    EXPECT_NEAR(mean / count, 0.0, 1e-9) << (l ? "L shape" : "rectangle");
  }
  EXPECT_LT(f.rms_residual, 1e-6);
  const torch::Tensor w = f.edge_weight;
  EXPECT_NEAR(w.min().item<double>(), 1.0, 1e-9);
}

/// A field over the pixels of an h x w image for which `in(r, c)` holds, z = 0.1 * index.
den::HeightField field_on(int64_t h, int64_t w, const std::function<bool(int64_t, int64_t)>& in) {
  den::HeightField f;
  f.height = h, f.width = w;
  std::vector<int64_t> pix;
  for (int64_t p = 0; p < h * w; ++p)
    if (in(p / w, p % w)) pix.push_back(p);
  f.pixel_index = torch::tensor(pix, torch::kInt64);
  f.z = torch::arange(static_cast<int64_t>(pix.size()), torch::kFloat64) * 0.1;
  return f;
}

/// Every triangle of the mesh counter-clockwise seen from +z; returns their total area in the xy plane.
double check_ccw_area(const den::TriangleMesh& m) {
  auto p = m.positions.accessor<float, 2>();
  auto t = m.triangles.accessor<int32_t, 2>();
  double area = 0;
  for (int64_t k = 0; k < t.size(0); ++k) {
    const int a = t[k][0], b = t[k][1], c = t[k][2];
    const double cross = (p[b][0] - p[a][0]) * (p[c][1] - p[a][1]) - (p[b][1] - p[a][1]) * (p[c][0] - p[a][0]);
    EXPECT_GT(cross, 0) << "triangle " << k;
    area += cross / 2;
  }
  return area;
}

// A full 4 x 5 grid has 3 x 4 blocks, 2 triangles each, covering 12 px^2; a 2 x 2 block missing any one pixel
// has one triangle over half a pixel^2; vertices at the pixel centres with the field's z, uvs at the centres.
TEST(HeightField, MeshTrianglesAndVertices) {
  const den::HeightField full = field_on(4, 5, [](int64_t, int64_t) { return true; });
  const torch::Tensor normals = torch::tensor({0.0, 0.0, 1.0}, torch::kFloat64).repeat({20, 1});
  const den::TriangleMesh m = den::height_field_mesh(full, normals);
  ASSERT_EQ(m.triangles.size(0), 2 * 3 * 4);
  ASSERT_EQ(m.triangles.scalar_type(), torch::kInt32);
  EXPECT_NEAR(check_ccw_area(m), 12.0, 1e-9);
  ASSERT_EQ(m.positions.scalar_type(), torch::kFloat32);
  ASSERT_EQ(m.normals.scalar_type(), torch::kFloat32);
  EXPECT_TRUE(torch::equal(m.normals, normals.to(torch::kFloat32)));
  auto p = m.positions.accessor<float, 2>();
  auto uv = m.uvs.accessor<float, 2>();
  for (int64_t i = 0; i < 20; ++i) {  // vertex i is point i, at row i / 5, col i % 5
    EXPECT_FLOAT_EQ(p[i][0], i % 5 + 0.5f);
    EXPECT_FLOAT_EQ(p[i][1], -(i / 5 + 0.5f));
    EXPECT_FLOAT_EQ(p[i][2], 0.1f * i);
    EXPECT_FLOAT_EQ(uv[i][0], (i % 5 + 0.5f) / 5);
    EXPECT_FLOAT_EQ(uv[i][1], (i / 5 + 0.5f) / 4);
  }
  for (int64_t missing = 0; missing < 4; ++missing) {
    const den::HeightField f = field_on(3, 3, [&](int64_t r, int64_t c) {
      return r >= 1 && c >= 1 && (r - 1) * 2 + (c - 1) != missing;  // the block at rows 1-2, cols 1-2
    });
    const den::TriangleMesh t = den::height_field_mesh(f, torch::tensor({0.0f, 0.0f, 1.0f}).repeat({3, 1}));
    ASSERT_EQ(t.triangles.size(0), 1) << "missing corner " << missing;
    EXPECT_NEAR(check_ccw_area(t), 0.5, 1e-9) << "missing corner " << missing;
  }
  // Two diagonal pixels only: no triangle.
  const den::HeightField diag = field_on(2, 2, [](int64_t r, int64_t c) { return r == c; });
  EXPECT_EQ(den::height_field_mesh(diag, torch::tensor({0.0f, 0.0f, 1.0f}).repeat({2, 1})).triangles.size(0), 0);
}

/// Expects fn to throw c10::Error whose message contains `needle`.
void expect_error(const std::function<void()>& fn, const std::string& needle) {
  EXPECT_THROW(fn(), c10::Error) << needle;
  try {
    fn();
  } catch (const c10::Error& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << "message: " << e.what();
  }
}

TEST(HeightField, BadInputNamesArgument) {
  const torch::Tensor n = torch::tensor({0.0, 0.0, 1.0}, torch::kFloat64).repeat({4, 1});
  const torch::Tensor pix = torch::tensor({0, 1, 2, 3}, torch::kInt64);
  EXPECT_NO_THROW(den::integrate_normals(n, pix, 2, 2));
  expect_error([&] { den::integrate_normals(n.narrow(1, 0, 2), pix, 2, 2); }, "normals must be [n_p, 3]");
  expect_error([&] { den::integrate_normals(n.narrow(0, 0, 3), pix, 2, 2); }, "normals must be [n_p, 3] = [4, 3]");
  expect_error([&] { den::integrate_normals(n.to(torch::kInt64), pix, 2, 2); }, "normals must be float32");
  expect_error([&] { den::integrate_normals(n, pix.to(torch::kInt32), 2, 2); }, "pixel_index must be a 1-D int64");
  expect_error([&] { den::integrate_normals(n, pix.reshape({2, 2}), 2, 2); }, "pixel_index must be a 1-D int64");
  expect_error(
      [&] {
        den::integrate_normals(n, torch::tensor({0, 2, 1, 3}, torch::kInt64), 2, 2);
      },
      "pixel_index must be strictly increasing");
  expect_error([&] { den::integrate_normals(n, pix, 1, 2); }, "pixel_index[2]");
  torch::Tensor back = n.clone();
  back[2][2] = 0.0;
  expect_error([&] { den::integrate_normals(back, pix, 2, 2); }, "normals[2]");
  expect_error([&] { den::integrate_normals(back, pix, 2, 2); }, "n_z <= 0");
  torch::Tensor nan = n.clone();
  nan[3][0] = std::nan("");
  expect_error([&] { den::integrate_normals(nan, pix, 2, 2); }, "normals[3]");
  expect_error([&] { den::integrate_normals(nan, pix, 2, 2); }, "not finite");
  expect_error([&] { den::integrate_normals(n, pix, 2, 2, den::NormalIntegrationOptions().min_nz(0)); },
               "options.min_nz");
  const den::HeightField empty =
      den::integrate_normals(torch::zeros({0, 3}), torch::zeros({0}, torch::kInt64), 2, 2);  // allowed
  EXPECT_EQ(empty.z.size(0), 0);
  EXPECT_EQ(empty.edge_weight.size(0), 0);
  const den::HeightField f = den::integrate_normals(n, pix, 2, 2);
  expect_error([&] { den::height_field_mesh(f, n.narrow(0, 0, 3)); }, "normals must be [n_p, 3]");
  den::HeightField bad = f;
  bad.z = f.z.narrow(0, 0, 3);
  expect_error([&] { den::height_field_mesh(bad, n); }, "field.z");
}

}  // namespace
