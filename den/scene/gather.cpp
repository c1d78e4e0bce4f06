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

/// Unit geometric normals of the mesh's triangles, [n_t, 3] float32, oriented by the winding (counter-clockwise
/// front), as the renderer orients them.
torch::Tensor triangle_normals(const TriangleMesh& mesh) {
  auto tri = mesh.triangles.to(torch::kInt64);
  auto p = mesh.positions.to(torch::kFloat32);
  auto a = p.index_select(0, tri.select(1, 0)), b = p.index_select(0, tri.select(1, 1)),
       c = p.index_select(0, tri.select(1, 2));
  return torch::nn::functional::normalize(torch::cross(b - a, c - a, 1),
                                          torch::nn::functional::NormalizeFuncOptions().dim(1));
}

/// What each pixel's centre ray sees first, traced only inside the rectangle the mesh projects to: the distance
/// to it (depth [H * W] float32, +inf where the ray misses), and for the pixels that hit, their index, the hit
/// point and the hit triangle's geometric normal (winding order).
struct SurfaceView {
  torch::Tensor depth;
  torch::Tensor pixel;            ///< [k] int64 row * W + col
  torch::Tensor point, normal;    ///< [k, 3] float32
};

SurfaceView surface_view(const RayScene& rays, const PinholeCamera& cam, const CameraFrame& frame,
                         const torch::Tensor& projected, const torch::Tensor& face_normals, int64_t* n_rays) {
  const int64_t H = cam.height, W = cam.width;
  SurfaceView out;
  out.depth = torch::full({H * W}, std::numeric_limits<float>::infinity(), torch::kFloat32);
  const int64_t c0 = std::max<int64_t>(0, static_cast<int64_t>(std::floor(projected.select(1, 0).min().item<float>())) - 1);
  const int64_t c1 = std::min<int64_t>(W, static_cast<int64_t>(std::ceil(projected.select(1, 0).max().item<float>())) + 1);
  const int64_t r0 = std::max<int64_t>(0, static_cast<int64_t>(std::floor(projected.select(1, 1).min().item<float>())) - 1);
  const int64_t r1 = std::min<int64_t>(H, static_cast<int64_t>(std::ceil(projected.select(1, 1).max().item<float>())) + 1);
  out.pixel = torch::empty({0}, torch::kInt64);
  out.point = out.normal = torch::empty({0, 3}, torch::kFloat32);
  if (c1 <= c0 || r1 <= r0) return out;
  auto cols = torch::arange(c0, c1, torch::kFloat32), rows = torch::arange(r0, r1, torch::kFloat32);
  auto grid = torch::meshgrid({rows, cols}, "ij");
  auto xc = ((grid[1] + 0.5f - cam.cx) / cam.fx).reshape(-1), yc = ((grid[0] + 0.5f - cam.cy) / cam.fy).reshape(-1);
  auto d_cam = torch::stack({xc, yc, torch::ones_like(xc)}, 1);
  auto d = torch::nn::functional::normalize(torch::matmul(d_cam, frame.R.t()),
                                            torch::nn::functional::NormalizeFuncOptions().dim(1));
  auto hits = rays.intersect(frame.c.expand({d.size(0), 3}).contiguous(), d.contiguous());
  *n_rays += d.size(0);
  auto index = (grid[0].to(torch::kInt64) * W + grid[1].to(torch::kInt64)).reshape(-1);
  out.depth.index_put_({index}, hits.t);
  auto hit = hits.hit.nonzero().squeeze(1);
  out.pixel = index.index_select(0, hit);
  out.point = frame.c + d.index_select(0, hit) * hits.t.index_select(0, hit).unsqueeze(1);
  out.normal = face_normals.index_select(0, hits.triangle.index_select(0, hit));
  return out;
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
/// where the texel's tangent plane predicts. The plane (the texel's position X and geometric normal n_g) meets
/// pixel p's centre ray c + t d at t_p = ((X - c).n_g) / (d.n_g); a hit nearer than t_p - tol is an occluder, a miss or a hit beyond t_p + tol the silhouette. The plane takes the slope
/// out, so tol only has to allow for the surface's curve away from its plane across the footprint:
/// `tolerance` pixel footprints (dist / focal) times (1 + tan theta_o), plus 1e-4 of the scene's scale.
torch::Tensor footprint_on_surface(const torch::Tensor& depth, const PinholeCamera& cam, const CameraFrame& frame,
                                   const torch::Tensor& x0, const torch::Tensor& y0, const torch::Tensor& X,
                                   const torch::Tensor& n_g, const torch::Tensor& dist, const torch::Tensor& cos_o,
                                   double tolerance, double scale) {
  const int64_t W = cam.width;
  const double focal = 0.5 * (cam.fx + cam.fy);
  auto tan_o = torch::sqrt((1 - cos_o * cos_o).clamp_min(0)) / cos_o;
  auto tol = tolerance * dist / focal * (1 + tan_o) + 1e-4 * scale;
  auto plane = ((X - frame.c) * n_g).sum(1);  // (X - c).n_g < 0 for a face towards the camera
  auto ok = torch::ones_like(x0, torch::kBool);
  for (int dy = 0; dy <= 1; ++dy)
    for (int dx = 0; dx <= 1; ++dx) {
      auto px = x0 + dx, py = y0 + dy;
      auto d_cam = torch::stack({(px.to(torch::kFloat32) + 0.5f - cam.cx) / cam.fx,
                                 (py.to(torch::kFloat32) + 0.5f - cam.cy) / cam.fy, torch::ones_like(dist)}, 1);
      auto d = torch::nn::functional::normalize(torch::matmul(d_cam, frame.R.t()),
                                                torch::nn::functional::NormalizeFuncOptions().dim(1));
      auto dn = (d * n_g).sum(1);
      auto t_p = plane / dn.clamp_max(-1e-6);  // a ray along or behind the plane never meets its front
      auto t = depth.index_select(0, py * W + px);
      ok = ok & (dn < -1e-6) & ((t - t_p).abs() <= tol);
    }
  return ok;
}

/// The light's visibility from every pixel's hit point: [n_pixels] float32, 1 where a shadow ray reaches the
/// light from a face turned towards it, else 0 (shadowed, facing away, or no hit). The gather samples this shadow
/// image bilinearly where it samples the photograph, so a texel at a shadow's edge gets V in (0, 1): the share
/// of its footprint the light reaches, as the pixels it reads average lit and shadowed surface. (A shadow ray
/// from the texel alone gives 0 or 1; on DamagedHelmet under point lights its edges held most of the error the
/// true materials leave.)
torch::Tensor lit_pixels(const RayScene& rays, const SurfaceView& s, const LightAtTexels& light, int64_t n_pixels,
                         int64_t* n_rays) {
  auto lit = torch::zeros({n_pixels}, torch::kFloat32);
  if (s.pixel.numel() == 0) return lit;
  auto wi = light.directional ? light.wi.slice(0, 0, 1).expand({s.pixel.size(0), 3}).contiguous()
                              : torch::nn::functional::normalize(
                                    light.position - s.point, torch::nn::functional::NormalizeFuncOptions().dim(1));
  auto front = (s.normal * wi).sum(1) > 0;
  auto idx = front.nonzero().squeeze(1);
  if (idx.numel() == 0) return lit;
  auto p = s.point.index_select(0, idx).contiguous(), n = s.normal.index_select(0, idx).contiguous();
  auto visible = light.directional
                     ? rays.visible_directions(p, n, wi.index_select(0, idx).contiguous())
                     : rays.visible_points(p, n, light.position.expand({idx.size(0), 3}).contiguous());
  *n_rays += idx.size(0);
  lit.index_put_({s.pixel.index_select(0, idx)}, visible.to(torch::kFloat32));
  return lit;
}

/// One image's observations at every texel, written into column j of the capture's tensors.
struct Columns {
  torch::Tensor I, P, L, M, V;
};

void gather_image(const SceneDescription& scene, size_t j, const TriangleMesh& mesh, const RayScene& rays,
                  const torch::Tensor& face_normals, const TextureAtlas& atlas, const GatherOptions& options, bool colocated, Columns& out,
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
      const auto surface = surface_view(rays, cam, frame, projected, face_normals, &stats.camera_rays);
      stats.seconds_camera += since(t0);  // the closest-hit rays alone: the footprint test is tensor work
      M = M & footprint_on_surface(surface.depth, cam, frame, x0, y0, X, atlas.geometric_normal, dist,
                                   cos_o.clamp_min(1e-3), options.depth_tolerance(), rays.scale());
      // Co-located: the light sits at the camera, so what the camera sees is lit (V = 1 where M).
      if (image.light.type != LightType::Colocated) {
        t0 = Clock::now();
        const auto lit = lit_pixels(rays, surface, light, cam.width * cam.height, &stats.shadow_rays);
        V = bilinear(lit.view({-1, 1}), cam.width, x0, y0, (u - x0f).clamp(0, 1), (v - y0f).clamp(0, 1)).squeeze(1);
        stats.seconds_light += since(t0);
      }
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
  TORCH_CHECK(options.depth_tolerance() > 0, "gather_scene: depth_tolerance must be > 0, got ",
              options.depth_tolerance());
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
  const torch::Tensor face_normals = triangle_normals(mesh);

  bool colocated = true;
  for (const auto& image : scene.images) colocated = colocated && image.light.type == LightType::Colocated;
  const int64_t n_p = atlas.n_p(), m = static_cast<int64_t>(scene.images.size());
  auto f = torch::kFloat32;
  Columns cols{torch::zeros({n_p, m, 3}, f), torch::zeros({n_p, m, colocated ? 1 : 4}, f),
               torch::zeros({n_p, m, 3}, f), torch::zeros({n_p, m}, torch::kBool), torch::ones({n_p, m}, f)};
  for (size_t j = 0; j < scene.images.size(); ++j) {
    gather_image(scene, j, mesh, rays, face_normals, atlas, options, colocated, cols, out.stats);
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
