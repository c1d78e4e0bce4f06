#include <den/scene/gather.h>

#include <den/data/geometry.h>
#include <den/scene/ray_scene.h>
#include <den/scene/scene_image.h>

#include <chrono>
#include <cmath>

namespace den {
namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

/// The camera's rotation (world from camera, [3, 3] float32: columns are the camera's x, y, z axes) and centre.
struct CameraFrame {
  torch::Tensor R, c;
  explicit CameraFrame(const PinholeCamera& cam) {
    const auto& m = cam.camera_to_world;
    R = torch::tensor({m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]}, torch::kFloat64)
            .view({3, 3})
            .to(torch::kFloat32);
    c = torch::tensor({m[3], m[7], m[11]}, torch::kFloat64).to(torch::kFloat32);
  }
  /// World points [k, 3] in camera coordinates: R^T (x - c), as rows.
  torch::Tensor to_camera(const torch::Tensor& x) const { return torch::matmul(x - c, R); }
};

std::string camera_field(const SceneDescription& scene, size_t j) {
  return scene.source + ": images[" + std::to_string(j) + "].camera";
}

/// Object captures keep the whole mesh in front of every camera: a vertex at or behind the image plane means a
/// wrong pose (or a camera inside the object), and projecting it would fold the image.
void check_in_front(const SceneDescription& scene, size_t j, const CameraFrame& frame, const TriangleMesh& mesh) {
  const auto z = frame.to_camera(mesh.positions).select(1, 2);
  const int64_t behind = (z <= 0).sum().item<int64_t>();
  TORCH_CHECK(behind == 0, camera_field(scene, j), ".camera_to_world: ", behind, " of ", mesh.n_vertices(),
              " mesh vertices lie at or behind the camera (z <= 0 in camera coordinates); expected the whole object",
              " in front of the camera (OpenCV convention: z forward)");
}

/// Distance to the first surface along each pixel's centre ray ([H * W] float32, +inf where the ray misses),
/// traced only inside the rectangle the mesh projects to.
torch::Tensor depth_map(const RayScene& rays, const PinholeCamera& cam, const CameraFrame& frame,
                        const torch::Tensor& projected, int64_t* n_rays) {
  const int64_t H = cam.height, W = cam.width;
  auto depth = torch::full({H * W}, std::numeric_limits<float>::infinity(), torch::kFloat32);
  const int64_t c0 = std::max<int64_t>(0, static_cast<int64_t>(std::floor(projected.select(1, 0).min().item<float>())) - 1);
  const int64_t c1 = std::min<int64_t>(W, static_cast<int64_t>(std::ceil(projected.select(1, 0).max().item<float>())) + 1);
  const int64_t r0 = std::max<int64_t>(0, static_cast<int64_t>(std::floor(projected.select(1, 1).min().item<float>())) - 1);
  const int64_t r1 = std::min<int64_t>(H, static_cast<int64_t>(std::ceil(projected.select(1, 1).max().item<float>())) + 1);
  if (c1 <= c0 || r1 <= r0) return depth;
  auto cols = torch::arange(c0, c1, torch::kFloat32), rows = torch::arange(r0, r1, torch::kFloat32);
  auto grid = torch::meshgrid({rows, cols}, "ij");
  auto xc = ((grid[1] + 0.5f - cam.cx) / cam.fx).reshape(-1), yc = ((grid[0] + 0.5f - cam.cy) / cam.fy).reshape(-1);
  auto d_cam = torch::stack({xc, yc, torch::ones_like(xc)}, 1);
  auto d = torch::nn::functional::normalize(torch::matmul(d_cam, frame.R.t()),
                                            torch::nn::functional::NormalizeFuncOptions().dim(1));
  auto hits = rays.intersect(frame.c.expand({d.size(0), 3}).contiguous(), d.contiguous());
  *n_rays += d.size(0);
  auto index = (grid[0].to(torch::kInt64) * W + grid[1].to(torch::kInt64)).reshape(-1);
  depth.index_put_({index}, hits.t);
  return depth;
}

/// The light of one image at the texels: unit directions to it [n_p, 3], irradiance [n_p, 3], and the target
/// of shadow rays (point lights) or the direction (directional).
struct LightAtTexels {
  torch::Tensor wi, E;
  bool directional = false;
  torch::Tensor position;  ///< [3] (point, co-located)
};

LightAtTexels light_at(const SceneLight& light, const CameraFrame& frame, const torch::Tensor& X) {
  LightAtTexels out;
  auto intensity = torch::tensor({light.intensity[0], light.intensity[1], light.intensity[2]}, torch::kFloat64)
                       .to(torch::kFloat32);
  if (light.type == LightType::Directional) {
    out.directional = true;
    auto d = torch::tensor({light.direction[0], light.direction[1], light.direction[2]}, torch::kFloat64)
                 .to(torch::kFloat32);
    out.wi = d.expand({X.size(0), 3});
    out.E = intensity.expand({X.size(0), 3});
    return out;
  }
  out.position = light.type == LightType::Colocated
                     ? frame.c
                     : torch::tensor({light.position[0], light.position[1], light.position[2]}, torch::kFloat64)
                           .to(torch::kFloat32);
  auto to_light = out.position - X;
  auto r2 = (to_light * to_light).sum(1, true);
  out.wi = to_light / r2.sqrt();
  out.E = intensity / r2;  // a point light's irradiance falls off as 1 / r^2
  return out;
}

/// Bilinear lookup of `image` [H * W, C] at pixel-centre coordinates (x0 + fx, y0 + fy); indices in range.
torch::Tensor bilinear(const torch::Tensor& image, int64_t W, const torch::Tensor& x0, const torch::Tensor& y0,
                       const torch::Tensor& fx, const torch::Tensor& fy) {
  auto at = [&](const torch::Tensor& dx, const torch::Tensor& dy) {
    return image.index_select(0, (y0 + dy) * W + (x0 + dx));
  };
  auto zero = torch::zeros_like(x0), one = torch::ones_like(x0);
  auto wx = fx.unsqueeze(1), wy = fy.unsqueeze(1);
  return (at(zero, zero) * (1 - wx) + at(one, zero) * wx) * (1 - wy) + (at(zero, one) * (1 - wx) + at(one, one) * wx) * wy;
}

/// Where the camera sees the texel itself: each of the four pixels of its bilinear footprint hits the surface
/// within `tol` of the texel's own distance. A nearer hit is an occluder; a miss or a much farther hit is the
/// silhouette. tol allows for the surface's slope across one pixel: 3 pixel footprints times (1 + tan theta_o).
torch::Tensor footprint_on_surface(const torch::Tensor& depth, int64_t W, const torch::Tensor& x0,
                                   const torch::Tensor& y0, const torch::Tensor& dist, const torch::Tensor& cos_o,
                                   double focal, double scale) {
  auto tan_o = torch::sqrt((1 - cos_o * cos_o).clamp_min(0)) / cos_o;
  auto tol = 3.0 * dist / focal * (1 + tan_o) + 1e-4 * scale;
  auto ok = torch::ones_like(x0, torch::kBool);
  for (int dy = 0; dy <= 1; ++dy)
    for (int dx = 0; dx <= 1; ++dx) {
      auto t = depth.index_select(0, (y0 + dy) * W + (x0 + dx));
      ok = ok & ((t - dist).abs() <= tol);
    }
  return ok;
}

/// One image's observations at every texel, written into column j of the capture's tensors.
struct Columns {
  torch::Tensor I, P, L, M, V;
};

void gather_image(const SceneDescription& scene, size_t j, const TriangleMesh& mesh, const RayScene& rays,
                  const TextureAtlas& atlas, const GatherOptions& options, bool colocated, Columns& out,
                  GatherStats& stats) {
  const SceneImage& image = scene.images[j];
  const PinholeCamera& cam = image.camera;
  const CameraFrame frame(cam);
  check_in_front(scene, j, frame, mesh);
  auto t0 = Clock::now();
  const SceneImagePixels px = load_scene_image(scene, j);
  stats.seconds_images += since(t0);

  const auto& X = atlas.position;
  const auto& n = atlas.normal;
  auto xc = frame.to_camera(X);
  auto z = xc.select(1, 2);
  auto u = xc.select(1, 0) / z * cam.fx + cam.cx - 0.5, v = xc.select(1, 1) / z * cam.fy + cam.cy - 0.5;
  auto x0f = torch::floor(u), y0f = torch::floor(v);
  auto inside = (x0f >= 0) & (x0f <= cam.width - 2) & (y0f >= 0) & (y0f <= cam.height - 2);
  auto x0 = x0f.clamp(0, cam.width - 2).to(torch::kInt64), y0 = y0f.clamp(0, cam.height - 2).to(torch::kInt64);
  auto to_cam = frame.c - X;
  auto dist = to_cam.norm(2, 1);
  auto wo = to_cam / dist.unsqueeze(1);
  auto cos_o = (wo * n).sum(1);
  auto facing = (cos_o >= options.min_view_cosine()) & ((wo * atlas.geometric_normal).sum(1) > 0);
  auto M = inside & facing;

  const LightAtTexels light = light_at(image.light, frame, X);
  auto cos_i = (light.wi * n).sum(1);
  M = M & (cos_i > 0);

  torch::Tensor V = torch::ones_like(cos_i);
  if (options.visibility()) {
    t0 = Clock::now();
    auto projected = torch::stack({u + 0.5, v + 0.5}, 1).index({inside});
    if (projected.size(0) > 0) {
      auto depth = depth_map(rays, cam, frame, projected, &stats.camera_rays);
      M = M & footprint_on_surface(depth, cam.width, x0, y0, dist, cos_o.clamp_min(1e-3),
                                   0.5 * (cam.fx + cam.fy), rays.scale());
    }
    stats.seconds_camera += since(t0);
    // Co-located: the light sits at the camera, so what the camera sees is lit (V = 1 where M).
    if (image.light.type != LightType::Colocated) {
      t0 = Clock::now();
      auto idx = M.nonzero().squeeze(1);
      if (idx.numel() > 0) {
        auto Xs = X.index_select(0, idx), ns = atlas.geometric_normal.index_select(0, idx);
        auto lit = light.directional
                       ? rays.visible_directions(Xs, ns, light.wi.index_select(0, idx))
                       : rays.visible_points(Xs, ns, light.position.expand({idx.size(0), 3}).contiguous());
        V.index_put_({idx}, lit.to(torch::kFloat32));
        stats.shadow_rays += idx.size(0);
      }
      stats.seconds_light += since(t0);
    }
  }

  auto rgb = px.rgb.view({-1, 3});
  auto sampled = bilinear(rgb, cam.width, x0, y0, (u - x0f).clamp(0, 1), (v - y0f).clamp(0, 1));
  auto sat = bilinear(px.saturated.view({-1, 1}).to(torch::kFloat32), cam.width, x0, y0,
                      (u - x0f).clamp(0, 1), (v - y0f).clamp(0, 1)).squeeze(1) > 0;
  M = M & ~sat;
  auto Mf = M.to(torch::kFloat32).unsqueeze(1);
  out.I.select(1, static_cast<int64_t>(j)).copy_(sampled * Mf);
  out.L.select(1, static_cast<int64_t>(j)).copy_(light.E);
  out.M.select(1, static_cast<int64_t>(j)).copy_(M);
  out.V.select(1, static_cast<int64_t>(j)).copy_(V * M.to(torch::kFloat32) + (1 - M.to(torch::kFloat32)));
  if (colocated)
    out.P.select(1, static_cast<int64_t>(j)).copy_(cos_o.clamp(0, 1).unsqueeze(1));
  else
    out.P.select(1, static_cast<int64_t>(j)).copy_(cosines_from_directions(n, light.wi, wo));
}

}  // namespace

TextureCapture gather_scene(const SceneDescription& scene, const GatherOptions& options) {
  TORCH_CHECK(options.texture_size() >= 1 && options.texture_size() <= 16384, scene.source,
              ": texture size must be in [1, 16384], got ", options.texture_size());
  TORCH_CHECK(options.min_observations() >= 1, "gather_scene: min_observations must be >= 1");
  TORCH_CHECK(options.min_view_cosine() > 0 && options.min_view_cosine() < 1,
              "gather_scene: min_view_cosine must be in (0, 1), got ", options.min_view_cosine());
  const auto t_start = Clock::now();
  torch::NoGradGuard no_grad;
  TextureCapture out;
  // UVs outside [0, 1)^2 repeat (glTF's default sampler): rasterise_atlas wraps them, as den synth's layout does.
  const TriangleMesh mesh = load_gltf(scene.resolve(scene.mesh));
  auto t0 = Clock::now();
  TextureAtlas atlas = rasterise_atlas(mesh, options.texture_size());
  out.stats.seconds_atlas = since(t0);
  out.stats.covered_texels = atlas.n_p();
  out.stats.overlapping_texels = atlas.overlapping;
  const RayScene rays(mesh);

  bool colocated = true;
  for (const auto& image : scene.images) colocated = colocated && image.light.type == LightType::Colocated;
  const int64_t n_p = atlas.n_p(), m = static_cast<int64_t>(scene.images.size());
  auto f = torch::kFloat32;
  Columns cols{torch::zeros({n_p, m, 3}, f), torch::zeros({n_p, m, colocated ? 1 : 4}, f),
               torch::zeros({n_p, m, 3}, f), torch::zeros({n_p, m}, torch::kBool), torch::ones({n_p, m}, f)};
  for (size_t j = 0; j < scene.images.size(); ++j) {
    gather_image(scene, j, mesh, rays, atlas, options, colocated, cols, out.stats);
    out.image_names.push_back(scene.images[j].file);
  }

  auto count = cols.M.sum(1);
  auto keep = (count >= options.min_observations()).nonzero().squeeze(1);
  out.dropped_texels = atlas.texel.index({count < options.min_observations()});
  auto pick = [&](const torch::Tensor& t) { return t.index_select(0, keep).contiguous(); };
  out.obs.I = pick(cols.I);
  out.obs.P = pick(cols.P);
  out.obs.L = pick(cols.L);
  out.obs.M = pick(cols.M);
  if (options.visibility()) out.obs.V = pick(cols.V);
  atlas.texel = atlas.texel.index_select(0, keep);
  atlas.position = pick(atlas.position);
  atlas.normal = pick(atlas.normal);
  atlas.geometric_normal = pick(atlas.geometric_normal);
  atlas.triangle = atlas.triangle.index_select(0, keep);
  atlas.barycentric = pick(atlas.barycentric);
  out.atlas = std::move(atlas);
  out.brdf = BrdfOptions().colocated(colocated).fresnel(!colocated);
  TORCH_CHECK(keep.numel() > 0, scene.source, ": no texel is seen in at least ", options.min_observations(),
              " images (of ", m, "); check the cameras and the mesh");
  out.stats.seconds_total = since(t_start);
  return out;
}

}  // namespace den
