#include <den/train/app/relight_scene.h>
#include <den/util/tensor_options.h>

#include <den/data/diligent.h>
#include <den/data/geometry.h>
#include <den/modules/loss.h>
#include <den/render/tabulated_surface.h>
#include <den/scene/atlas_fill.h>
#include <den/scene/scene_image.h>
#include <den/scene/texture_map.h>
#include <den/train/tabulated_fit.h>

#include <cmath>

namespace den {
namespace {


/// R_y(angle) [3, 3] float64: a rotation about +y.
torch::Tensor rotation_y(double angle) {
  const double c = std::cos(angle), s = std::sin(angle);
  return torch::tensor({c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c}, kF64).reshape({3, 3});
}

/// The camera orbited by `angle` about the vertical line through `centre`.
PinholeCamera orbit(PinholeCamera cam, double angle, const torch::Tensor& centre) {
  if (angle == 0) return cam;
  auto c2w = torch::tensor(std::vector<double>(cam.camera_to_world.begin(), cam.camera_to_world.end()), kF64).reshape({4, 4});
  auto R = rotation_y(angle);
  auto rot = torch::matmul(R, c2w.slice(0, 0, 3).slice(1, 0, 3));
  auto eye = torch::matmul(R, c2w.slice(0, 0, 3).select(1, 3) - centre) + centre;
  auto out = torch::eye(4, kF64);
  out.slice(0, 0, 3).slice(1, 0, 3).copy_(rot);
  out.slice(0, 0, 3).select(1, 3).copy_(eye);
  auto a = out.contiguous();
  std::copy(a.data_ptr<double>(), a.data_ptr<double>() + 16, cam.camera_to_world.begin());
  return cam;
}

torch::Tensor vec(const std::array<double, 3>& v) { return torch::tensor({v[0], v[1], v[2]}, kF64); }

/// [n_p, C] values at the capture's pixels -> [H, W, 3] (grey repeated), 0 elsewhere.
torch::Tensor scatter_image(const Capture& c, const torch::Tensor& values) {
  auto v = values.to(torch::kFloat32);
  if (v.size(1) == 1) v = v.expand({-1, 3});
  auto image = torch::zeros({c.height * c.width, 3}, torch::kFloat32);
  image.index_copy_(0, c.pixel_index, v.contiguous());
  return image.view({c.height, c.width, 3});
}

torch::Tensor scatter_mask(const Capture& c, const torch::Tensor& m) {
  auto mask = torch::zeros({c.height * c.width}, torch::kBool);
  mask.index_put_({c.pixel_index}, m);
  return mask.view({c.height, c.width});
}

}  // namespace

FittedTexture fitted_weight_texture(const TriangleMesh& mesh, const Capture& c, const torch::Tensor& z) {
  // The atlas as the gather rasterised it: its texels the fit left out take their nearest fitted neighbour on the
  // surface, and the texels outside every chart the UV dilation (so a bilinear lookup at a chart's border reads
  // the chart).
  const auto atlas = rasterise_atlas(mesh, c.height);
  auto all = fill_from_nearest_texels(atlas, c.pixel_index, z.to(torch::kFloat64));
  return {TextureMap(c.height, atlas.texel, all, -1), atlas.n_p() - c.pixel_index.numel()};
}

RelightScene::RelightScene(const SavedModel& saved) : saved_(&saved) {
  const auto& c = saved.capture.capture;
  if (const auto* m = tabulated_model(*saved.fit)) model_ = relightable_model(*m, &extrapolated_);
  const bool mesh = is_scene_capture(saved.data);
  if (!mesh) {
    TORCH_CHECK(c.height > 0 && c.pixel_index.defined() && c.normals.defined(), "den relight: ", c.source,
                " has no image space and normals to relight");
    return;
  }
  TORCH_CHECK(model_.has_value(), "den relight: a mesh capture is relit through the tabulated model (den, rden, ",
              "io); the fit in ", saved.dir, " is ", saved.fit->method());
  scene_ = read_scene(saved.data);
  mesh_ = load_gltf(scene_->resolve(scene_->mesh));
  rays_ = std::make_shared<RayScene>(*mesh_);
  const auto fitted = fitted_weight_texture(*mesh_, c, saved.fit->weights());
  const auto& weights = fitted.weights;
  filled_texels_ = fitted.filled_texels;
  surface_.mesh = &*mesh_;
  surface_.rays = rays_.get();
  surface_.brdf = tabulated_surface(*model_, weights);
  surface_.sampling = tabulated_surface_sampling(*model_, weights);
}

int64_t RelightScene::n_images() const { return saved_->capture.capture.obs.m(); }

SceneLight RelightScene::view_light(int64_t view) const {
  TORCH_CHECK(view >= 0 && view < n_images(), "den relight: --view ", view, " is not an image of the capture (0 to ",
              n_images() - 1, ")");
  if (scene_) return scene_->images[static_cast<size_t>(view)].light;
  const auto& c = saved_->capture.capture;
  TORCH_CHECK(c.light_dirs.defined(), "den relight: ", c.source, " records no light directions");
  SceneLight light;
  light.type = LightType::Directional;
  auto d = c.light_dirs[view].to(torch::kFloat64);
  auto e = c.obs.L.select(1, view)[0].to(torch::kFloat64);  // L is per image (broadcast over points)
  if (e.numel() == 1) e = e.expand({3});
  for (int i = 0; i < 3; ++i) {
    light.direction[i] = d[i].item<double>();
    light.intensity[i] = e[i].item<double>();
  }
  return light;
}

RelitImage RelightScene::render(const RelightShot& shot, const RenderOptions& options) const {
  TORCH_CHECK(shot.light.has_value() != (shot.envmap != nullptr), "den relight: a shot has one light or one map");
  return is_mesh() ? render_mesh(shot, options) : render_normal_map(shot, options);
}

RelitImage RelightScene::render_normal_map(const RelightShot& shot, const RenderOptions& o) const {
  const auto& c = saved_->capture.capture;
  auto R = rotation_y(-shot.rotation);  // world -> the turned lighting's frame
  auto n = torch::matmul(c.normals.to(torch::kFloat64), R.t());
  auto wo = torch::matmul(torch::tensor({0.0, 0.0, 1.0}, kF64).unsqueeze(0), R.t()).expand_as(n);
  RelitImage out;
  torch::Tensor values;
  if (shot.light) {
    const auto& l = *shot.light;
    TORCH_CHECK(l.type != LightType::Point, "den relight: a normal-map capture has no positions; point lights need a ",
                "mesh capture (use a directional or co-located light)");
    auto d = l.type == LightType::Colocated ? torch::tensor({0.0, 0.0, 1.0}, kF64) : vec(l.direction);
    // Observations of one image as the loader builds them (den/data/diligent.cpp), then the fit's renderer. The
    // turntable turns the light instead of the normals here: the same cosines.
    auto wi = torch::matmul(R, d / d.norm());
    const auto dtype = c.obs.I.scalar_type();
    Observations obs;
    obs.P = cosines_from_directions(c.normals.to(dtype).unsqueeze(1), wi.to(dtype).view({1, 1, 3}),
                                    torch::tensor({0.0, 0.0, 1.0}, dtype).view({1, 1, 3}))
                .contiguous();
    if (c.brdf.colocated()) obs.P = obs.P.narrow(2, 0, 1).contiguous();
    auto e = vec(l.intensity).to(dtype);
    if (c.obs.channels() == 1) e = e.mean().view({1});
    obs.L = e.view({1, 1, -1}).expand({c.obs.n_p(), 1, c.obs.channels()}).contiguous();
    obs.I = torch::zeros_like(obs.L);
    obs.M = (obs.P.select(2, 0) > DiligentOptions().min_cosine()) & (c.brdf.colocated() ? obs.P.select(2, 0) > 0 : obs.P.select(2, 1) > 0);
    values = saved_->fit->render(prepare(obs, c.brdf, "den relight")).select(1, 0);
    out.mask = scatter_mask(c, torch::ones({c.obs.n_p()}, torch::kBool));
  } else {
    TORCH_CHECK(model_.has_value(), "den relight: environment maps are rendered through the tabulated model (den, ",
                "rden, io); the fit in ", saved_->dir, " is ", saved_->fit->method());
    auto f = tabulated_brdf(*model_, saved_->fit->weights());
    values = shade_environment(*shot.envmap, f, n, wo, EnvironmentShadingOptions().spp(o.spp()).seed(o.seed()), {},
                               tabulated_sampling(*model_, saved_->fit->weights()));
    out.mask = scatter_mask(c, torch::ones({c.obs.n_p()}, torch::kBool));
  }
  out.radiance = scatter_image(c, values);
  return out;
}

RelitImage RelightScene::render_mesh(const RelightShot& shot, const RenderOptions& o) const {
  TORCH_CHECK(shot.camera || shot.view >= 0, "den relight: a mesh capture needs a camera (--camera JSON or --view K)");
  const auto bounds = mesh_bounds(*mesh_).to(torch::kFloat64);
  auto camera = shot.camera ? *shot.camera : scene_->images[static_cast<size_t>(shot.view)].camera;
  camera = orbit(camera, shot.rotation, bounds.mean(0));
  auto view = shot.light ? render_view(surface_, camera, *shot.light, o) : render_environment(surface_, camera, *shot.envmap, o);
  RelitImage out;
  out.radiance = view.radiance;
  out.mask = view.coverage > 0;
  out.camera_rays = camera.width * camera.height * o.samples_per_pixel();
  const double covered = view.coverage.sum().item<double>();  // front hits / samples_per_pixel
  const bool shadowed = !shot.light || shot.light->type != LightType::Colocated;
  out.shadow_rays = shadowed ? static_cast<int64_t>(std::llround(covered * (shot.light ? o.samples_per_pixel() : o.spp()))) : 0;
  return out;
}

std::pair<torch::Tensor, torch::Tensor> RelightScene::photo(int64_t view) const {
  TORCH_CHECK(view >= 0 && view < n_images(), "den relight: image ", view, " is not in the capture");
  if (scene_) {
    auto p = load_scene_image(*scene_, static_cast<size_t>(view));
    return {p.rgb, ~p.saturated};
  }
  const auto& c = saved_->capture.capture;
  return {scatter_image(c, c.obs.I.select(1, view)), scatter_mask(c, c.obs.M.select(1, view))};
}

torch::Tensor RelightScene::observed_pixels(int64_t view) const {
  const auto& c = saved_->capture.capture;
  if (!scene_) return scatter_mask(c, c.obs.M.select(1, view));
  const int64_t S = c.height;
  auto valid = torch::zeros({S * S}, torch::kBool);
  valid.index_put_({c.pixel_index}, c.obs.M.select(1, view));
  const auto px = pixel_surface(surface_, scene_->images[static_cast<size_t>(view)].camera);
  // The texel under each pixel centre's uv (REPEAT wrap), as the atlas numbers them.
  auto col = torch::remainder(torch::floor(px.uv.select(2, 0) * S), S).to(torch::kInt64);
  auto row = torch::remainder(torch::floor(px.uv.select(2, 1) * S), S).to(torch::kInt64);
  return px.front & valid.index_select(0, (row * S + col).reshape(-1)).view(px.front.sizes());
}

double RelightScene::fit_psnr_db(int64_t view) const {
  auto obs = saved_->capture.split.image(view);
  return psnr_from_mse(squared_error(saved_->fit->render(obs), obs).mse().item<double>());
}

}  // namespace den
