#include <den/train/app/export.h>

#include <den/export/ggx_fit.h>
#include <den/export/gltf_writer.h>
#include <den/scene/scene_description.h>
#include <den/scene/texture_map.h>
#include <den/train/app/relight_scene.h>
#include <den/train/app/run.h>
#include <den/train/tabulated_fit.h>

#include <chrono>

namespace den {
namespace {

/// The weights over a whole texture, and the mesh they belong to.
struct TexturedSurface {
  TriangleMesh mesh;
  torch::Tensor weights;  ///< [H, W, n_c] float64
  torch::Tensor normals;  ///< [H, W, 3] tangent-space normals (normal maps), else undefined
  int64_t filled = 0;
};

TexturedSurface mesh_surface(const SavedModel& s) {
  const auto& c = s.capture.capture;
  const auto scene = read_scene(s.data);
  TexturedSurface t;
  t.mesh = load_gltf(scene.resolve(scene.mesh));
  const auto fitted = fitted_weight_texture(t.mesh, c, s.fit->weights());
  t.weights = fitted.weights.map();
  t.filled = fitted.filled_texels;
  return t;
}

TexturedSurface normal_map_surface(const SavedModel& s) {
  const auto& c = s.capture.capture;
  TORCH_CHECK(c.height > 0 && c.normals.defined(), "den export: ", c.source, " has no image space and normals");
  TexturedSurface t;
  t.mesh = quad_mesh(c.height, c.width);
  t.weights = TextureMap(c.height, c.width, c.pixel_index, s.fit->weights().to(torch::kFloat64), -1).map();
  // The capture frame (x right, y up, z towards the camera) is the quad's tangent frame (quad_mesh).
  auto n = TextureMap(c.height, c.width, c.pixel_index, c.normals.to(torch::kFloat64), -1).map();
  t.normals = n / n.norm(2, 2, true).clamp_min(1e-12);
  t.filled = c.height * c.width - c.pixel_index.numel();
  return t;
}

}  // namespace

nlohmann::json run_export(const ExportOptions& o) {
  const auto start = std::chrono::steady_clock::now();
  TORCH_CHECK(!o.model().empty(), "den export: --model DIR is required");
  TORCH_CHECK(!o.gltf().empty(), "den export: --gltf FILE.glb is required");
  const auto saved = load_saved_model(o.model(), o.data());
  const auto* model = tabulated_model(*saved.fit);
  TORCH_CHECK(model, "den export: only tabulated fits (den, rden, io) export their tables; the fit in ", saved.dir,
              " is ", saved.fit->method());
  const bool mesh = is_scene_capture(saved.data);
  auto surface = mesh ? mesh_surface(saved) : normal_map_surface(saved);
  // Without Fresnel a basis's specular at normal incidence is its k_s itself (F0 folded in: docs/design.md 3).
  auto f0 = model->options().fresnel() ? model->f0() : torch::ones({model->n_c()}, torch::kFloat64);
  const auto bases = basis_materials(model->basis(), f0);
  const auto textures = material_textures(bases, surface.weights.to(torch::kFloat32));

  GltfAsset asset;
  asset.mesh = surface.mesh;
  asset.base_color = textures.base_color;
  asset.metallic_roughness = textures.metallic_roughness;
  if (surface.normals.defined()) asset.normal_texture = surface.normals.to(torch::kFloat32);
  nlohmann::json basis_json = nlohmann::json::array();
  for (const auto& b : bases)
    basis_json.push_back({{"alpha", b.fit.alpha},
                          {"roughness", b.fit.roughness},
                          {"k_s", b.fit.scale},
                          {"ggx_relative_error", b.fit.relative_error},
                          {"metallic", b.metallic},
                          {"base_color", std::vector<float>(b.base_color.data_ptr<float>(), b.base_color.data_ptr<float>() + 3)}});
  asset.den = {{"format", "den-svbrdf"},
               {"version", 1},
               {"model", saved.model},
               {"data", saved.data},
               {"kind", mesh ? "mesh" : "normal_map"},
               {"texture", {{"height", surface.weights.size(0)}, {"width", surface.weights.size(1)}}},
               {"bases", basis_json},
               {"filled_texels", surface.filled}};
  for (const auto& [key, t] : saved.fit->state()) asset.den_tensors["state." + key] = t.contiguous();
  asset.den_tensors["points"] = saved.capture.capture.pixel_index.to(torch::kInt64).contiguous();
  asset.den_tensors["weight_texture"] = surface.weights.to(torch::kFloat32).contiguous();
  if (saved.capture.shadow_horizons.elevation.defined()) {  // the fit's V (train/app/shadow_refine.h)
    asset.den_tensors["shadow_horizons"] = saved.capture.shadow_horizons.elevation.contiguous();
    asset.den_tensors["shadow_horizons_set"] = saved.capture.shadow_horizons.set.to(torch::kInt32).contiguous();
  }
  write_glb(o.gltf(), asset);
  return {{"gltf", o.gltf()},
          {"model", o.model()},
          {"kind", mesh ? "mesh" : "normal_map"},
          {"bases", basis_json},
          {"texture", {{"height", surface.weights.size(0)}, {"width", surface.weights.size(1)}}},
          {"filled_texels", surface.filled},
          {"triangles", surface.mesh.n_triangles()},
          {"seconds", std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count()}};
}

}  // namespace den
