#include <den/scene/normal_map_shadows.h>

#include <den/scene/ray_scene.h>
#include <den/util/checks.h>

#include <chrono>
#include <cmath>

namespace den {
namespace {

/// `rays` unit directions on the cone of half-angle `half_angle` (radians) about the unit `d` [3] (float64), or d
/// itself when rays == 1: [rays, 3].
torch::Tensor cone_directions(const torch::Tensor& d, int64_t rays, double half_angle) {
  if (rays == 1) return d.unsqueeze(0);
  // An orthonormal frame (t, b, d): t from the axis least aligned with d.
  const auto a = std::abs(d[0].item<double>()) < 0.9 ? torch::tensor({1.0, 0.0, 0.0}, torch::kFloat64)
                                                      : torch::tensor({0.0, 1.0, 0.0}, torch::kFloat64);
  const auto perpendicular = torch::cross(d, a, 0);
  const auto t = perpendicular / perpendicular.norm();
  const auto b = torch::cross(d, t, 0);
  std::vector<torch::Tensor> out;
  for (int64_t k = 0; k < rays; ++k) {
    const double phi = 2.0 * M_PI * k / rays;
    out.push_back(std::cos(half_angle) * d + std::sin(half_angle) * (std::cos(phi) * t + std::sin(phi) * b));
  }
  return torch::stack(out);
}

}  // namespace

CastShadows cast_shadows(const torch::Tensor& normals, const torch::Tensor& pixel_index, int64_t height,
                         int64_t width, const torch::Tensor& light_dirs, const CastShadowOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  TORCH_CHECK(light_dirs.defined() && light_dirs.dim() == 2 && light_dirs.size(1) == 3,
              "cast_shadows: light_dirs must be [m, 3], got ", shape_string(light_dirs));
  TORCH_CHECK(torch::isfinite(light_dirs).all().item<bool>(), "cast_shadows: light_dirs has NaN or Inf");
  TORCH_CHECK(options.rays() >= 1, "cast_shadows: rays must be >= 1, got ", options.rays());
  TORCH_CHECK(options.offset() >= 0 && options.tolerance() >= 0 && options.penumbra_deg() >= 0 &&
                  options.penumbra_deg() < 45,
              "cast_shadows: offset and tolerance must be >= 0 and penumbra_deg in [0, 45)");
  CastShadows s;
  TORCH_CHECK(normals.defined() && normals.dim() == 2 && normals.size(1) == 3,
              "cast_shadows: normals must be [n_p, 3], got ", shape_string(normals));
  // Silhouette pixels can hold normals edge-on or slightly past it (DiLiGenT's cat has n_z down to -0.02): the
  // integration's slope clamp (min_nz) bounds their slope anyway, so they are lifted to n_z = 1e-3 for it.
  auto facing_camera = normals.to(torch::kFloat64).clone();
  facing_camera.select(1, 2).clamp_min_(1e-3);
  facing_camera = facing_camera / facing_camera.norm(2, 1, true);
  s.field = integrate_normals(facing_camera, pixel_index, height, width, options.integration());
  const auto mesh = height_field_mesh(s.field, normals);
  const RayScene scene(mesh);
  const int64_t n_p = normals.size(0), m = light_dirs.size(0), K = options.rays();
  const auto n = normals.to(torch::kFloat32).contiguous();
  const auto origins = (mesh.positions + static_cast<float>(options.offset()) * n).repeat({K, 1});  // [K n_p, 3]
  const auto t_far = torch::full({K * n_p}, std::numeric_limits<float>::infinity(), torch::kFloat32);
  const auto dirs = light_dirs.to(torch::kFloat64);
  s.V = torch::empty({n_p, m}, torch::kFloat32);
  for (int64_t j = 0; j < m; ++j) {
    const auto d = dirs[j] / dirs[j].norm();
    const auto cone = cone_directions(d, K, options.penumbra_deg() * M_PI / 180.0).to(torch::kFloat32);
    const auto ray_dirs = cone.repeat_interleave(n_p, 0).contiguous();  // ray k of every point, then k + 1
    const auto blocked = scene.occluded(origins, ray_dirs, t_far, static_cast<float>(options.tolerance()));
    s.V.select(1, j).copy_(1.0f - blocked.to(torch::kFloat32).view({K, n_p}).mean(0));
  }
  s.rays = K * n_p * m;
  const auto facing = (n.to(torch::kFloat64).matmul(dirs.t()) > 0).to(torch::kFloat32);  // [n_p, m]
  s.shadowed_fraction = ((1.0f - s.V) * facing).sum().item<double>() / std::max(1.0, facing.sum().item<double>());
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return s;
}

}  // namespace den
