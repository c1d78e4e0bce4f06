#include <den/render/mesh_render.h>
#include <den/util/tensor_options.h>

#include <den/render/environment_shading.h>

#include <ATen/Parallel.h>

#include <cmath>

namespace den {
namespace {

const auto kI64 = torch::TensorOptions().dtype(torch::kInt64);

torch::Tensor unit_last(const torch::Tensor& v) {
  // Interpolated normals and face normals of non-degenerate triangles have length > 0; the floor keeps a
  // degenerate triangle's zero normal at 0 instead of NaN (it is then neither front- nor back-facing: 0).
  return v / v.norm(2, -1, true).clamp_min(1e-30);
}

torch::Tensor dot_last(const torch::Tensor& a, const torch::Tensor& b) { return (a * b).sum(-1); }

torch::Tensor vec(const std::array<double, 3>& v) { return torch::tensor({v[0], v[1], v[2]}, kF64); }

torch::Tensor f32(const torch::Tensor& t) { return t.to(torch::kFloat32).contiguous(); }

/// The front-face hits of a batch of rays: `ray` [m] indexes the rays, the rest is per hit, float64.
struct FrontHits {
  torch::Tensor ray, x, n, ng, uv, wo, origin;
};

/// Closest hits of rays (float64 [k, 3] each); `front` [k] receives whether each ray hit a front face.
FrontHits front_hits(const MeshSurface& s, const torch::Tensor& origins, const torch::Tensor& dirs,
                     torch::Tensor& front) {
  TORCH_CHECK(s.mesh && s.rays && s.brdf, "render: the MeshSurface needs a mesh, its rays and a BRDF");
  front = torch::zeros({origins.size(0)}, torch::kBool);
  FrontHits h;
  auto hits = s.rays->intersect(f32(origins), f32(dirs));
  auto idx = hits.hit.nonzero().squeeze(1);
  const auto& mesh = *s.mesh;
  auto vid = mesh.triangles.index_select(0, hits.triangle.index_select(0, idx)).to(torch::kInt64);  // [m, 3]
  auto bary = hits.barycentric.index_select(0, idx).to(torch::kFloat64).unsqueeze(2);            // [m, 3, 1]
  auto gather = [&](const torch::Tensor& attr) {  // [n_v, c] -> [m, 3, c] float64
    return attr.index_select(0, vid.reshape(-1)).to(torch::kFloat64).reshape({vid.size(0), 3, attr.size(1)});
  };
  auto corners = gather(mesh.positions);
  auto x = (bary * corners).sum(1);
  auto ng = unit_last(torch::cross(corners.select(1, 1) - corners.select(1, 0), corners.select(1, 2) - corners.select(1, 0), 1));
  auto o = origins.index_select(0, idx);
  auto wo = unit_last(o - x);
  auto facing = dot_last(ng, wo) > 0;
  front.index_put_({idx}, facing);
  auto keep = facing.nonzero().squeeze(1);
  auto pick = [&](const torch::Tensor& t) { return t.index_select(0, keep); };
  h.ray = pick(idx);
  h.x = pick(x);
  h.n = unit_last(pick((bary * gather(mesh.normals)).sum(1)));
  h.uv = pick((bary * gather(mesh.uvs)).sum(1));
  h.ng = pick(ng);
  h.wo = pick(wo);
  h.origin = pick(o);
  return h;
}

/// Pinhole rays through the sub-pixel points `offsets` [spp, 2] of pixels [p0, p1): unit directions
/// [(p1 - p0) * spp, 3] float64, pixel-major.
torch::Tensor camera_rays(const PinholeCamera& cam, int64_t p0, int64_t p1, const torch::Tensor& offsets) {
  auto rotation = torch::tensor(std::vector<double>(cam.camera_to_world.begin(), cam.camera_to_world.end()), kF64)
                      .reshape({4, 4})
                      .slice(0, 0, 3)
                      .slice(1, 0, 3);
  auto p = torch::arange(p0, p1, kI64);
  auto col = torch::remainder(p, cam.width).to(torch::kFloat64).unsqueeze(1) + offsets.select(1, 0).unsqueeze(0);
  auto row = torch::div(p, cam.width, "floor").to(torch::kFloat64).unsqueeze(1) + offsets.select(1, 1).unsqueeze(0);
  auto d_cam = torch::stack({(col - cam.cx) / cam.fx, (row - cam.cy) / cam.fy, torch::ones_like(col)}, 2);
  return unit_last(torch::matmul(d_cam.reshape({-1, 3}), rotation.t()));
}

/// Sub-pixel offsets of the s x s stratified grid: [s^2, 2] (x, y) in (0, 1).
torch::Tensor stratified_offsets(int64_t spp) {
  const int64_t s = static_cast<int64_t>(std::llround(std::sqrt(static_cast<double>(spp))));
  auto cells = (torch::arange(s, kF64) + 0.5) / static_cast<double>(s);
  auto grid = torch::meshgrid({cells, cells}, "ij");
  return torch::stack({grid[1].reshape(-1), grid[0].reshape(-1)}, 1);
}

/// Render a camera's pixels chunk by chunk: `shade(chunk, origins, dirs, front&)` returns [rays, 3] radiance.
ViewImage render_pixels(const PinholeCamera& cam, const RenderOptions& o,
                        const std::function<torch::Tensor(int64_t, const torch::Tensor&, const torch::Tensor&,
                                                          torch::Tensor&)>& shade) {
  check_render_options(o);
  const int64_t h = cam.height, w = cam.width, spp = o.samples_per_pixel(), n_pixels = h * w;
  TORCH_CHECK(h > 0 && w > 0, "render: the camera's image is ", w, " x ", h, " pixels");
  const int64_t pixels_per_chunk = std::max<int64_t>(1, o.chunk_rays() / spp);
  const int64_t n_chunks = (n_pixels + pixels_per_chunk - 1) / pixels_per_chunk;
  auto eye = vec(cam.centre());
  auto offsets = stratified_offsets(spp);
  auto radiance = torch::zeros({n_pixels, spp, 3}, kF64);
  auto hit = torch::zeros({n_pixels, spp}, torch::kBool);
  at::parallel_for(0, n_chunks, 1, [&](int64_t begin, int64_t end) {
    for (int64_t c = begin; c < end; ++c) {
      const int64_t p0 = c * pixels_per_chunk, p1 = std::min(n_pixels, p0 + pixels_per_chunk);
      auto d = camera_rays(cam, p0, p1, offsets);
      auto origins = eye.unsqueeze(0).expand_as(d);
      torch::Tensor front;
      auto value = shade(c, origins, d, front);
      radiance.slice(0, p0, p1).copy_(value.reshape({p1 - p0, spp, 3}));
      hit.slice(0, p0, p1).copy_(front.reshape({p1 - p0, spp}));
    }
  });
  ViewImage image;
  image.radiance = radiance.mean(1).reshape({h, w, 3}).to(torch::kFloat32);
  image.coverage = hit.to(torch::kFloat32).mean(1).reshape({h, w});
  return image;
}

}  // namespace

void check_render_options(const RenderOptions& o) {
  const auto s = static_cast<int64_t>(std::llround(std::sqrt(static_cast<double>(o.samples_per_pixel()))));
  TORCH_CHECK(o.samples_per_pixel() >= 1 && s * s == o.samples_per_pixel(),
              "render: samples_per_pixel expected a perfect square (1, 4, 9, 16, ...), got ", o.samples_per_pixel());
  TORCH_CHECK(o.shadow_offset() > 0.0 && o.shadow_offset() < 0.1, "render: shadow_offset expected in (0, 0.1), got ",
              o.shadow_offset());
  TORCH_CHECK(o.chunk_rays() >= 1, "render: chunk_rays expected >= 1, got ", o.chunk_rays());
}

namespace {
void check_environment_spp(const RenderOptions& o) {
  TORCH_CHECK(o.spp() >= 2 * o.samples_per_pixel() && o.spp() % (2 * o.samples_per_pixel()) == 0,
              "render: spp expected a multiple of 2 x samples_per_pixel (", 2 * o.samples_per_pixel(), "), got ",
              o.spp());
}
}  // namespace

torch::Tensor shade_rays(const MeshSurface& s, const torch::Tensor& origins_in, const torch::Tensor& dirs_in,
                         const SceneLight& light, double shadow_offset, torch::Tensor* front_out) {
  auto origins = origins_in.to(torch::kFloat64), dirs = dirs_in.to(torch::kFloat64);
  auto radiance = torch::zeros({origins.size(0), 3}, kF64);
  torch::Tensor front;
  auto h = front_hits(s, origins, dirs, front);
  if (front_out) *front_out = front;
  if (h.ray.numel() == 0) return radiance;
  torch::Tensor wi, irradiance_scale;
  if (light.type == LightType::Directional) {
    wi = unit_last(vec(light.direction)).unsqueeze(0).expand_as(h.x);
    irradiance_scale = torch::ones({h.x.size(0)}, kF64);
  } else {
    // Co-located: the light sits at the camera centre, i.e. at each ray's origin.
    auto lp = light.type == LightType::Colocated ? h.origin : vec(light.position).unsqueeze(0).expand_as(h.x);
    auto to_light = lp - h.x;
    auto r2 = dot_last(to_light, to_light);
    wi = to_light / r2.sqrt().unsqueeze(1);
    irradiance_scale = 1.0 / r2;
  }
  auto li = ((dot_last(h.ng, wi) > 0) & (dot_last(h.n, wi) > 0)).nonzero().squeeze(1);
  if (li.numel() == 0) return radiance;
  auto pick = [&](const torch::Tensor& t) { return t.index_select(0, li); };
  auto xs = pick(h.x), ns = pick(h.n), ngs = pick(h.ng), wis = pick(wi);
  auto v = torch::ones({li.size(0)}, kF64);
  if (light.type == LightType::Point)
    v = s.rays->visible_points(f32(xs), f32(ngs), f32(vec(light.position).unsqueeze(0).expand_as(xs)), shadow_offset)
            .to(torch::kFloat64);
  else if (light.type == LightType::Directional)
    v = s.rays->visible_directions(f32(xs), f32(ngs), f32(wis), shadow_offset).to(torch::kFloat64);
  auto f = s.brdf(pick(h.uv), xs, wis, pick(h.wo), ns);
  auto e = pick(irradiance_scale) * dot_last(ns, wis) * v;  // dot_last(ns, wis) > 0 on the lit set
  radiance.index_put_({h.ray.index_select(0, li)}, f * e.unsqueeze(1) * vec(light.intensity).unsqueeze(0));
  return radiance;
}

ViewImage render_view(const MeshSurface& surface, const PinholeCamera& camera, const SceneLight& light,
                      const RenderOptions& o) {
  return render_pixels(camera, o, [&](int64_t, const torch::Tensor& origins, const torch::Tensor& d, torch::Tensor& front) {
    return shade_rays(surface, origins, d, light, o.shadow_offset(), &front);
  });
}

ViewImage render_environment(const MeshSurface& s, const PinholeCamera& camera, const EnvironmentMap& map,
                             const RenderOptions& o) {
  check_environment_spp(o);  // render_pixels checks the rest
  const int64_t per_hit = o.spp() / o.samples_per_pixel();
  return render_pixels(camera, o, [&](int64_t chunk, const torch::Tensor& origins, const torch::Tensor& d, torch::Tensor& front) {
    auto radiance = torch::zeros({origins.size(0), 3}, kF64);
    auto h = front_hits(s, origins, d, front);
    if (h.ray.numel() == 0) return radiance;
    WorldBrdf f = [&](const torch::Tensor& point, const torch::Tensor& wi, const torch::Tensor& wo, const torch::Tensor& n) {
      return s.brdf(h.uv.index_select(0, point), h.x.index_select(0, point), wi, wo, n);
    };
    // A direction below the geometric face is blocked by the surface itself (as a light behind it is above).
    EnvironmentVisibility v = [&](const torch::Tensor& point, const torch::Tensor& wi) {
      auto x = h.x.index_select(0, point), ng = h.ng.index_select(0, point);
      auto above = (dot_last(ng, wi) > 0).to(torch::kFloat64);
      return s.rays->visible_directions(f32(x), f32(ng), f32(wi), o.shadow_offset()).to(torch::kFloat64) * above;
    };
    BrdfSampling sampling;
    if (s.sampling.sample && s.sampling.pdf) {
      sampling.sample = [&](const torch::Tensor& point, const torch::Tensor& wo, const torch::Tensor& n, const torch::Tensor& u) {
        return s.sampling.sample(h.uv.index_select(0, point), h.x.index_select(0, point), wo, n, u);
      };
      sampling.pdf = [&](const torch::Tensor& point, const torch::Tensor& wi, const torch::Tensor& wo, const torch::Tensor& n) {
        return s.sampling.pdf(h.uv.index_select(0, point), h.x.index_select(0, point), wi, wo, n);
      };
    }
    auto shading = EnvironmentShadingOptions().spp(per_hit).seed(o.seed() + static_cast<uint64_t>(chunk));
    radiance.index_put_({h.ray}, shade_environment(map, f, h.n, h.wo, shading, v, sampling));
    return radiance;
  });
}

PixelSurface pixel_surface(const MeshSurface& s, const PinholeCamera& cam) {
  TORCH_CHECK(cam.height > 0 && cam.width > 0, "pixel_surface: the camera's image is ", cam.width, " x ", cam.height);
  auto d = camera_rays(cam, 0, cam.height * cam.width, stratified_offsets(1));
  auto origins = vec(cam.centre()).unsqueeze(0).expand_as(d);
  torch::Tensor front;
  auto h = front_hits(s, origins, d, front);
  auto uv = torch::zeros({d.size(0), 2}, kF64);
  uv.index_put_({h.ray}, h.uv);
  return {front.view({cam.height, cam.width}), uv.view({cam.height, cam.width, 2})};
}

std::pair<torch::Tensor, torch::Tensor> tangent_frame(const torch::Tensor& n) {
  auto x = n.select(1, 0), y = n.select(1, 1), z = n.select(1, 2);
  auto sign = torch::where(z >= 0, torch::ones_like(z), -torch::ones_like(z));
  auto a = -1.0 / (sign + z);
  auto b = x * y * a;
  auto t = torch::stack({1.0 + sign * x * x * a, sign * b, -sign * x}, 1);
  auto bt = torch::stack({b, sign + y * y * a, -y}, 1);
  return {t, bt};
}

torch::Tensor to_local(const torch::Tensor& w, const torch::Tensor& t, const torch::Tensor& b, const torch::Tensor& n) {
  return torch::stack({dot_last(w, t), dot_last(w, b), dot_last(w, n)}, 1);
}

}  // namespace den
