#include <den/synth/rig.h>

#include <ATen/CPUGeneratorImpl.h>

#include <algorithm>
#include <cmath>

namespace den {
namespace {

using Vec3 = std::array<double, 3>;
// pi (3 - sqrt(5)): successive spiral points turn by this angle, so any prefix covers the cap evenly.
constexpr double kGoldenAngle = 2.399963229728653;
constexpr double kDeg = M_PI / 180.0;

Vec3 sub(const Vec3& a, const Vec3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Vec3 add_scaled(const Vec3& a, const Vec3& b, double s) { return {a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]}; }
double dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
Vec3 normalised(const Vec3& a) {
  const double n = std::sqrt(dot(a, a));
  TORCH_CHECK(n > 0.0, "den synth rig: cannot normalise a zero vector");
  return {a[0] / n, a[1] / n, a[2] / n};
}

// Unit direction at elevation `el` (radians above the x-z plane) and azimuth `az` about +y.
Vec3 direction(double el, double az) {
  return {std::cos(el) * std::cos(az), std::sin(el), std::cos(el) * std::sin(az)};
}

std::vector<Vec3> sphere_directions(const RigOptions& o) {
  const int64_t n = o.views();
  const double y_min = std::sin(o.min_elevation_deg() * kDeg);
  std::vector<Vec3> dirs;
  for (int64_t i = 0; i < n; ++i) {
    // Equal-area cells: y steps uniformly over [y_min, 1] (Archimedes), the azimuth by the golden angle.
    const double y = 1.0 - (1.0 - y_min) * (static_cast<double>(i) + 0.5) / static_cast<double>(n);
    dirs.push_back(direction(std::asin(y), static_cast<double>(i) * kGoldenAngle));
  }
  return dirs;
}

std::vector<Vec3> turntable_directions(const RigOptions& o) {
  // More rings than views would leave rings empty: each view gets its own ring then.
  const int64_t n = o.views(), rings = std::min(o.rings(), o.views());
  std::vector<Vec3> dirs;
  for (int64_t j = 0; j < rings; ++j) {
    const double t = rings == 1 ? 0.5 : static_cast<double>(j) / static_cast<double>(rings - 1);
    const double el = (o.min_elevation_deg() + t * (o.max_elevation_deg() - o.min_elevation_deg())) * kDeg;
    const int64_t count = n / rings + (j < n % rings ? 1 : 0);
    for (int64_t i = 0; i < count; ++i) {
      const double az = 2.0 * M_PI * (static_cast<double>(i) + 0.5 * static_cast<double>(j % 2)) /
                        static_cast<double>(count);
      dirs.push_back(direction(el, az));
    }
  }
  return dirs;
}

// `v` rotated by `angle` about a random axis perpendicular to it (Rodrigues with a . v = 0).
Vec3 rotate_off(const Vec3& v, double angle, at::Generator& gen) {
  for (;;) {
    auto r = torch::randn({3}, gen, torch::TensorOptions().dtype(torch::kFloat64));
    Vec3 a{r[0].item<double>(), r[1].item<double>(), r[2].item<double>()};
    a = add_scaled(a, v, -dot(a, v));
    // A draw almost parallel to v leaves too little to normalise reliably: draw again (probability ~1e-6).
    if (dot(a, a) < 1e-6) continue;
    a = normalised(a);
    const Vec3 axv = cross(a, v);
    return add_scaled({v[0] * std::cos(angle), v[1] * std::cos(angle), v[2] * std::cos(angle)}, axv,
                      std::sin(angle));
  }
}

}  // namespace

RigLayout parse_rig_layout(const std::string& name) {
  if (name == "sphere") return RigLayout::Sphere;
  if (name == "turntable") return RigLayout::Turntable;
  TORCH_CHECK(false, "den synth: rig expected 'sphere' or 'turntable', got '", name, "'");
}
RigLights parse_rig_lights(const std::string& name) {
  if (name == "colocated") return RigLights::Colocated;
  if (name == "point") return RigLights::Point;
  TORCH_CHECK(false, "den synth: lights expected 'colocated' or 'point', got '", name, "'");
}
const char* rig_layout_name(RigLayout layout) { return layout == RigLayout::Sphere ? "sphere" : "turntable"; }
const char* rig_lights_name(RigLights lights) { return lights == RigLights::Colocated ? "colocated" : "point"; }

void check_rig_options(const RigOptions& o) {
  TORCH_CHECK(o.views() >= 1, "den synth: views expected >= 1, got ", o.views());
  TORCH_CHECK(o.image_size() >= 1, "den synth: image_size expected >= 1, got ", o.image_size());
  TORCH_CHECK(o.distance() > 1.0 && std::isfinite(o.distance()),
              "den synth: distance expected > 1 (bounding radii: the camera must be outside the sphere), got ",
              o.distance());
  TORCH_CHECK(o.fill() > 0.0 && o.fill() <= 1.0, "den synth: fill expected in (0, 1], got ", o.fill());
  TORCH_CHECK(o.min_elevation_deg() >= -90.0 && o.min_elevation_deg() < 90.0,
              "den synth: min_elevation_deg expected in [-90, 90), got ", o.min_elevation_deg());
  TORCH_CHECK(o.max_elevation_deg() >= o.min_elevation_deg() && o.max_elevation_deg() < 90.0,
              "den synth: max_elevation_deg expected in [min_elevation_deg, 90), got ", o.max_elevation_deg());
  TORCH_CHECK(o.rings() >= 1, "den synth: rings expected >= 1, got ", o.rings());
  TORCH_CHECK(o.light_angle_deg() > 0.0 && o.light_angle_deg() < 90.0,
              "den synth: light_angle_deg expected in (0, 90), got ", o.light_angle_deg());
}

PinholeCamera look_at_camera(const Vec3& eye, const Vec3& target, int64_t width, int64_t height, double focal) {
  const Vec3 forward = normalised(sub(target, eye));
  // |forward . y| > 0.999 (within 2.6 degrees of vertical): the cross product with +y loses its precision and
  // its meaning, so +z serves as up there.
  const Vec3 up = std::abs(forward[1]) > 0.999 ? Vec3{0, 0, 1} : Vec3{0, 1, 0};
  const Vec3 right = normalised(cross(forward, up));  // x: right in the image
  const Vec3 down = cross(forward, right);            // y: down (x cross y = z keeps the frame right-handed)
  PinholeCamera cam;
  cam.width = width;
  cam.height = height;
  cam.fx = cam.fy = focal;
  cam.cx = 0.5 * static_cast<double>(width);
  cam.cy = 0.5 * static_cast<double>(height);
  for (int r = 0; r < 3; ++r) {
    cam.camera_to_world[4 * r + 0] = right[r];
    cam.camera_to_world[4 * r + 1] = down[r];
    cam.camera_to_world[4 * r + 2] = forward[r];
    cam.camera_to_world[4 * r + 3] = eye[r];
  }
  return cam;
}

std::vector<RigView> make_rig(const RigOptions& o, const Vec3& centre, double radius) {
  check_rig_options(o);
  TORCH_CHECK(radius > 0.0 && std::isfinite(radius), "den synth: bounding radius expected > 0, got ", radius);
  const auto dirs = o.layout() == RigLayout::Sphere ? sphere_directions(o) : turntable_directions(o);
  const double d = o.distance() * radius;
  // The silhouette of the sphere seen from distance d has half-angle asin(R / d): tan = R / sqrt(d^2 - R^2).
  const double tan_half = 1.0 / std::sqrt(o.distance() * o.distance() - 1.0);
  const double focal = o.fill() * 0.5 * static_cast<double>(o.image_size()) / tan_half;
  auto gen = at::detail::createCPUGenerator(o.seed());
  std::vector<RigView> views;
  for (const auto& v : dirs) {
    RigView view;
    const Vec3 eye = add_scaled(centre, v, d);
    view.camera = look_at_camera(eye, centre, o.image_size(), o.image_size(), focal);
    if (o.lights() == RigLights::Colocated) {
      view.light.type = LightType::Colocated;
      view.light.position = eye;
    } else {
      view.light.type = LightType::Point;
      view.light.position = add_scaled(centre, rotate_off(v, o.light_angle_deg() * kDeg, gen), d);
    }
    view.light.intensity = {1.0, 1.0, 1.0};
    views.push_back(view);
  }
  return views;
}

std::pair<Vec3, double> bounding_sphere(const torch::Tensor& positions) {
  TORCH_CHECK(positions.dim() == 2 && positions.size(1) == 3 && positions.size(0) >= 1,
              "bounding_sphere: positions expected [n >= 1, 3], got ", positions.sizes());
  auto p = positions.to(torch::kFloat64);
  auto c = 0.5 * (std::get<0>(p.min(0)) + std::get<0>(p.max(0)));
  const double r = (p - c).norm(2, 1).max().item<double>();
  return {{c[0].item<double>(), c[1].item<double>(), c[2].item<double>()}, r};
}

}  // namespace den
