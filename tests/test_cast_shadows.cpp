// Cast shadows of a normal map from its own geometry (den/scene/normal_map_shadows.h): a
// hemisphere standing on a plane, seen from above under low lights, casts a shadow on the plane that the
// integrated height field and Embree's shadow rays predict, checked against the analytic shadow of the sphere.
#include <den/scene/normal_map_shadows.h>

#include <gtest/gtest.h>

#include <cmath>

namespace {

constexpr int64_t kSize = 96;
constexpr double kRadius = 20.0, kCx = 48.0, kCy = -48.0;  // camera coordinates: x = col + 0.5, y = -(row + 0.5)

struct Scene {
  torch::Tensor normals, pixel_index, on_plane;  // [n_p, 3], [n_p], [n_p] bool
  std::vector<std::array<double, 3>> position;
};

Scene hemisphere_on_plane() {
  Scene s;
  std::vector<double> n;
  std::vector<int64_t> index;
  std::vector<bool> plane;
  for (int64_t r = 0; r < kSize; ++r)
    for (int64_t c = 0; c < kSize; ++c) {
      const double x = c + 0.5, y = -(r + 0.5), dx = x - kCx, dy = y - kCy, d2 = dx * dx + dy * dy;
      const bool sphere = d2 < kRadius * kRadius;
      const double z = sphere ? std::sqrt(kRadius * kRadius - d2) : 0.0;
      if (sphere) n.insert(n.end(), {dx / kRadius, dy / kRadius, z / kRadius});
      else n.insert(n.end(), {0.0, 0.0, 1.0});
      index.push_back(r * kSize + c);
      plane.push_back(!sphere);
      s.position.push_back({x, y, z});
    }
  s.normals = torch::tensor(n, torch::kFloat64).view({-1, 3});
  s.pixel_index = torch::tensor(index, torch::kInt64);
  s.on_plane = torch::zeros({static_cast<int64_t>(plane.size())}, torch::kBool);
  for (size_t i = 0; i < plane.size(); ++i) s.on_plane[i] = static_cast<bool>(plane[i]);
  return s;
}

/// Whether the ray p + t l (t > 0) meets the sphere: the analytic shadow of the hemisphere on the plane.
bool sphere_blocks(const std::array<double, 3>& p, const std::array<double, 3>& l) {
  const double ox = p[0] - kCx, oy = p[1] - kCy, oz = p[2];
  const double b = ox * l[0] + oy * l[1] + oz * l[2], c = ox * ox + oy * oy + oz * oz - kRadius * kRadius;
  const double disc = b * b - c;
  return disc > 0 && -b + std::sqrt(disc) > 0;
}

}  // namespace

struct ShadowCase {
  const char* name;
  den::CastShadowOptions options;
  double agreement, recall;  // lower bounds
};

class CastShadowsOf : public ::testing::TestWithParam<ShadowCase> {};

TEST_P(CastShadowsOf, HemisphereOnAPlaneCastsTheAnalyticShadow) {
  const auto& param = GetParam();
  const auto s = hemisphere_on_plane();
  // Lights 25 degrees above the horizon, from eight azimuths, and one overhead (no shadow at all).
  std::vector<std::array<double, 3>> lights;
  for (int k = 0; k < 8; ++k) {
    const double phi = k * M_PI / 4, elevation = 25.0 * M_PI / 180;
    lights.push_back({std::cos(elevation) * std::cos(phi), std::cos(elevation) * std::sin(phi), std::sin(elevation)});
  }
  lights.push_back({0.0, 0.0, 1.0});
  auto dirs = torch::empty({static_cast<int64_t>(lights.size()), 3}, torch::kFloat64);
  for (size_t j = 0; j < lights.size(); ++j)
    for (int a = 0; a < 3; ++a) dirs[j][a] = lights[j][a];
  const auto shadows = den::cast_shadows(s.normals, s.pixel_index, kSize, kSize, dirs, param.options);
  ASSERT_EQ(shadows.V.sizes(), (torch::IntArrayRef{kSize * kSize, static_cast<int64_t>(lights.size())}));
  const auto V = shadows.V.accessor<float, 2>();
  int64_t agree = 0, total = 0, shadowed = 0, found = 0;
  for (int64_t i = 0; i < kSize * kSize; ++i) {
    if (!s.on_plane[i].item<bool>()) continue;
    for (size_t j = 0; j < lights.size(); ++j) {
      const bool truth = sphere_blocks(s.position[i], lights[j]);
      const bool predicted = V[i][j] < 0.5f;
      agree += truth == predicted;
      ++total;
      shadowed += truth;
      found += truth && predicted;
    }
  }
  ASSERT_GT(shadowed, 1000) << "the low lights must cast a sizeable shadow";
  const double agreement = double(agree) / total, recall = double(found) / shadowed;
  // The misses lie along the shadow's boundary: the integrated sphere stands about 1 px low (the crease where it
  // meets the plane), the lifted ray origin shifts the boundary by offset / tan(25 deg), and the penumbra rays
  // soften it. Measured: defaults (offset 1 px, 4 rays on a 1 degree cone) agreement 0.981, recall 0.799; offset
  // 0.25 px with one ray 0.989 and 0.905.
  EXPECT_GT(agreement, param.agreement) << "agreement " << agreement << ", recall " << recall;
  EXPECT_GT(recall, param.recall) << "agreement " << agreement << ", recall " << recall;
  // The overhead light casts no shadow anywhere.
  EXPECT_GT(shadows.V.select(1, 8).min().item<float>(), 0.99f);
  // Points on the sphere facing a light are never shadowed by a convex sphere on a plane.
  int64_t lit_sphere = 0, wrongly_shadowed = 0;
  for (int64_t i = 0; i < kSize * kSize; ++i) {
    if (s.on_plane[i].item<bool>()) continue;
    for (size_t j = 0; j < lights.size(); ++j) {
      const auto n = s.normals[i];
      const double cos_i = n[0].item<double>() * lights[j][0] + n[1].item<double>() * lights[j][1] +
                           n[2].item<double>() * lights[j][2];
      if (cos_i < 0.2) continue;  // away from the terminator, where the facets and the normals disagree
      ++lit_sphere;
      wrongly_shadowed += V[i][j] < 0.5f;
    }
  }
  EXPECT_LT(double(wrongly_shadowed) / lit_sphere, 0.01) << wrongly_shadowed << " of " << lit_sphere;
}

INSTANTIATE_TEST_SUITE_P(
    Options, CastShadowsOf,
    ::testing::Values(ShadowCase{"Defaults", den::CastShadowOptions(), 0.975, 0.78},
                      ShadowCase{"TightOneRay", den::CastShadowOptions().offset(0.25).rays(1), 0.985, 0.89}),
    [](const ::testing::TestParamInfo<ShadowCase>& info) { return std::string(info.param.name); });

TEST(CastShadows, BadLightsAreRefusedByName) {
  const auto s = hemisphere_on_plane();
  try {
    den::cast_shadows(s.normals, s.pixel_index, kSize, kSize, torch::zeros({3}));
    FAIL() << "a [3] light tensor was accepted";
  } catch (const c10::Error& e) {
    EXPECT_NE(std::string(e.what()).find("light_dirs"), std::string::npos) << e.what();
  }
  EXPECT_THROW(den::cast_shadows(s.normals, s.pixel_index, kSize, kSize, torch::full({1, 3}, NAN)), c10::Error);
}
