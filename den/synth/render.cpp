#include <den/synth/render.h>

#include <ATen/Parallel.h>

#include <cmath>

namespace den {
namespace {

const auto kF64 = torch::TensorOptions().dtype(torch::kFloat64);
const auto kI64 = torch::TensorOptions().dtype(torch::kInt64);
// Below this blend weight a material's term is skipped: it would change the pixel by less than float32 resolves.
constexpr double kMinWeight = 1e-9;

torch::Tensor unit(const torch::Tensor& v) {
  // Interpolated normals and face normals of non-degenerate triangles have length > 0; the floor keeps a
  // degenerate triangle's zero normal at 0 instead of NaN (it is then neither front- nor back-facing: 0).
  return v / v.norm(2, -1, true).clamp_min(1e-30);
}

torch::Tensor dot3(const torch::Tensor& a, const torch::Tensor& b) { return (a * b).sum(-1); }

torch::Tensor vec(const std::array<double, 3>& v) { return torch::tensor({v[0], v[1], v[2]}, kF64); }

// An orthonormal basis (t, b, n) for unit normals n [m, 3] (Duff et al. 2017, "Building an Orthonormal Basis,
// Revisited": continuous except across n_z = 0's sign switch, and exact for every n). The BRDFs are isotropic,
// so the tangent's azimuth does not matter.
std::pair<torch::Tensor, torch::Tensor> tangent_frame(const torch::Tensor& n) {
  auto x = n.select(1, 0), y = n.select(1, 1), z = n.select(1, 2);
  auto sign = torch::where(z >= 0, torch::ones_like(z), -torch::ones_like(z));
  auto a = -1.0 / (sign + z);
  auto b = x * y * a;
  auto t = torch::stack({1.0 + sign * x * x * a, sign * b, -sign * x}, 1);
  auto bt = torch::stack({b, sign + y * y * a, -y}, 1);
  return {t, bt};
}

torch::Tensor to_local(const torch::Tensor& w, const torch::Tensor& t, const torch::Tensor& b,
                       const torch::Tensor& n) {
  return torch::stack({dot3(w, t), dot3(w, b), dot3(w, n)}, 1);
}

// sum_k w_k(uv) f_k(wi, wo): uv [m, 2] and positions x [m, 3] (the texture's fallback), wi, wo [m, 3] local
// float64 -> [m, 3] float64, evaluated per material only where its weight matters.
torch::Tensor blended_brdf(const SynthScene& scene, const torch::Tensor& uv, const torch::Tensor& x,
                           const torch::Tensor& wi, const torch::Tensor& wo) {
  auto w = scene.texture().weights(uv, x);
  auto f = torch::zeros({uv.size(0), 3}, kF64);
  for (size_t k = 0; k < scene.materials().size(); ++k) {
    auto wk = w.select(1, static_cast<int64_t>(k));
    auto idx = (wk > kMinWeight).nonzero().squeeze(1);
    if (idx.numel() == 0) continue;
    auto fk = scene.materials()[k].eval(wi.index_select(0, idx), wo.index_select(0, idx));
    f.index_add_(0, idx, fk * wk.index_select(0, idx).unsqueeze(1));
  }
  return f;
}

}  // namespace

SynthScene::SynthScene(TriangleMesh mesh, std::vector<SynthMaterial> materials, MaterialTexture texture)
    : mesh_(std::move(mesh)), rays_(mesh_), materials_(std::move(materials)), texture_(std::move(texture)) {
  TORCH_CHECK(!materials_.empty(), "SynthScene: at least one material expected");
  TORCH_CHECK(static_cast<int64_t>(materials_.size()) == texture_.n_materials(), "SynthScene: ", materials_.size(),
              " materials but the material texture has ", texture_.n_materials());
}

void check_render_options(const RenderOptions& o) {
  const auto s = static_cast<int64_t>(std::llround(std::sqrt(static_cast<double>(o.samples_per_pixel()))));
  TORCH_CHECK(o.samples_per_pixel() >= 1 && s * s == o.samples_per_pixel(),
              "den synth: samples_per_pixel expected a perfect square (1, 4, 9, 16, ...), got ",
              o.samples_per_pixel());
  TORCH_CHECK(o.shadow_offset() > 0.0 && o.shadow_offset() < 0.1, "den synth: shadow_offset expected in (0, 0.1), got ",
              o.shadow_offset());
  TORCH_CHECK(o.chunk_rays() >= 1, "den synth: chunk_rays expected >= 1, got ", o.chunk_rays());
}

torch::Tensor shade_rays(const SynthScene& scene, const torch::Tensor& origins_in, const torch::Tensor& dirs_in,
                         const SceneLight& light, double shadow_offset, torch::Tensor* front_out) {
  const int64_t k = origins_in.size(0);
  auto origins = origins_in.to(torch::kFloat64), dirs = dirs_in.to(torch::kFloat64);
  auto radiance = torch::zeros({k, 3}, kF64);
  auto front = torch::zeros({k}, torch::kBool);
  auto hits = scene.rays().intersect(origins.to(torch::kFloat32).contiguous(), dirs.to(torch::kFloat32).contiguous());
  auto idx = hits.hit.nonzero().squeeze(1);
  if (idx.numel() > 0) {
    const auto& mesh = scene.mesh();
    auto vid = mesh.triangles.index_select(0, hits.triangle.index_select(0, idx)).to(torch::kInt64);  // [m, 3]
    auto bary = hits.barycentric.index_select(0, idx).to(torch::kFloat64).unsqueeze(2);            // [m, 3, 1]
    auto gather = [&](const torch::Tensor& attr) {  // [n_v, c] -> [m, 3, c] float64
      return attr.index_select(0, vid.reshape(-1)).to(torch::kFloat64).reshape({vid.size(0), 3, attr.size(1)});
    };
    auto corners = gather(mesh.positions);
    auto x = (bary * corners).sum(1);
    auto n = unit((bary * gather(mesh.normals)).sum(1));
    auto uv = (bary * gather(mesh.uvs)).sum(1);
    auto ng = unit(torch::cross(corners.select(1, 1) - corners.select(1, 0),
                                corners.select(1, 2) - corners.select(1, 0), 1));
    auto o = origins.index_select(0, idx);
    auto wo = unit(o - x);
    torch::Tensor wi, irradiance_scale, visible;
    if (light.type == LightType::Directional) {
      wi = unit(vec(light.direction)).unsqueeze(0).expand_as(x);
      irradiance_scale = torch::ones({x.size(0)}, kF64);
    } else {
      // Co-located: the light sits at the camera centre, i.e. at each ray's origin.
      auto lp = light.type == LightType::Colocated ? o : vec(light.position).unsqueeze(0).expand_as(x);
      auto to_light = lp - x;
      auto r2 = dot3(to_light, to_light);
      wi = to_light / r2.sqrt().unsqueeze(1);
      irradiance_scale = 1.0 / r2;
    }
    auto facing = dot3(ng, wo) > 0;
    auto lit = facing & (dot3(ng, wi) > 0) & (dot3(n, wi) > 0);
    front.index_put_({idx}, facing);
    auto li = lit.nonzero().squeeze(1);
    if (li.numel() > 0) {
      auto pick = [&](const torch::Tensor& t) { return t.index_select(0, li); };
      auto xs = pick(x), ns = pick(n), ngs = pick(ng), wis = pick(wi), wos = pick(wo);
      auto v = torch::ones({li.size(0)}, kF64);
      if (light.type == LightType::Point) {
        auto target = vec(light.position).unsqueeze(0).expand_as(xs).to(torch::kFloat32).contiguous();
        v = scene.rays()
                .visible_points(xs.to(torch::kFloat32).contiguous(), ngs.to(torch::kFloat32).contiguous(), target,
                                shadow_offset)
                .to(torch::kFloat64);
      } else if (light.type == LightType::Directional) {
        v = scene.rays()
                .visible_directions(xs.to(torch::kFloat32).contiguous(), ngs.to(torch::kFloat32).contiguous(),
                                    wis.to(torch::kFloat32).contiguous(), shadow_offset)
                .to(torch::kFloat64);
      }
      auto [t, b] = tangent_frame(ns);
      auto f = blended_brdf(scene, pick(uv), xs, to_local(wis, t, b, ns), to_local(wos, t, b, ns));
      auto e = pick(irradiance_scale) * dot3(ns, wis) * v;  // dot3(ns, wis) > 0 on the lit set
      auto value = f * e.unsqueeze(1) * vec(light.intensity).unsqueeze(0);
      radiance.index_put_({idx.index_select(0, li)}, value);
    }
  }
  if (front_out) *front_out = front;
  return radiance;
}

ViewImage render_view(const SynthScene& scene, const RigView& view, const RenderOptions& options) {
  check_render_options(options);
  const auto& cam = view.camera;
  const int64_t h = cam.height, w = cam.width, spp = options.samples_per_pixel();
  const int64_t s = static_cast<int64_t>(std::llround(std::sqrt(static_cast<double>(spp))));
  const int64_t n_pixels = h * w;
  const int64_t pixels_per_chunk = std::max<int64_t>(1, options.chunk_rays() / spp);
  const int64_t n_chunks = (n_pixels + pixels_per_chunk - 1) / pixels_per_chunk;
  auto rotation = torch::tensor(std::vector<double>(cam.camera_to_world.begin(), cam.camera_to_world.end()), kF64)
                      .reshape({4, 4})
                      .slice(0, 0, 3)
                      .slice(1, 0, 3);
  auto eye = vec(cam.centre());
  // Sub-pixel offsets of the s x s stratified grid: [spp, 2] (x, y) in (0, 1).
  auto cells = (torch::arange(s, kF64) + 0.5) / static_cast<double>(s);
  auto grid = torch::meshgrid({cells, cells}, "ij");
  auto offsets = torch::stack({grid[1].reshape(-1), grid[0].reshape(-1)}, 1);
  auto radiance = torch::zeros({n_pixels, spp, 3}, kF64);
  auto hit = torch::zeros({n_pixels, spp}, torch::kBool);
  at::parallel_for(0, n_chunks, 1, [&](int64_t begin, int64_t end) {
    for (int64_t c = begin; c < end; ++c) {
      const int64_t p0 = c * pixels_per_chunk, p1 = std::min(n_pixels, p0 + pixels_per_chunk);
      auto p = torch::arange(p0, p1, kI64);
      auto col = torch::remainder(p, w).to(torch::kFloat64).unsqueeze(1) + offsets.select(1, 0).unsqueeze(0);
      auto row = torch::div(p, w, "floor").to(torch::kFloat64).unsqueeze(1) + offsets.select(1, 1).unsqueeze(0);
      auto d_cam = torch::stack({(col - cam.cx) / cam.fx, (row - cam.cy) / cam.fy, torch::ones_like(col)}, 2);
      auto d = unit(torch::matmul(d_cam.reshape({-1, 3}), rotation.t()));
      auto o = eye.unsqueeze(0).expand_as(d);
      torch::Tensor front;
      auto value = shade_rays(scene, o, d, view.light, options.shadow_offset(), &front);
      radiance.slice(0, p0, p1).copy_(value.reshape({p1 - p0, spp, 3}));
      hit.slice(0, p0, p1).copy_(front.reshape({p1 - p0, spp}));
    }
  });
  ViewImage image;
  image.radiance = radiance.mean(1).reshape({h, w, 3}).to(torch::kFloat32);
  image.coverage = hit.to(torch::kFloat32).mean(1).reshape({h, w});
  return image;
}

}  // namespace den
