#include <den/synth/render.h>
#include <den/util/tensor_options.h>

namespace den {
namespace {

// Below this blend weight a material's term is skipped: it would change the pixel by less than float32 resolves.
constexpr double kMinWeight = 1e-9;

// sum_k w_k(uv) f_k(wi, wo): uv [m, 2] and positions x [m, 3] (the texture's fallback), wi, wo, n [m, 3] world
// float64 -> [m, 3] float64, evaluated per material, in n's local frame, only where its weight matters.
torch::Tensor blended_brdf(const SynthScene& scene, const torch::Tensor& uv, const torch::Tensor& x,
                           const torch::Tensor& wi_world, const torch::Tensor& wo_world, const torch::Tensor& n) {
  auto [t, b] = tangent_frame(n);
  auto wi = to_local(wi_world, t, b, n), wo = to_local(wo_world, t, b, n);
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

MeshSurface SynthScene::surface() const {
  MeshSurface s;
  s.mesh = &mesh_;
  s.rays = &rays_;
  s.brdf = [this](const torch::Tensor& uv, const torch::Tensor& x, const torch::Tensor& wi, const torch::Tensor& wo,
                  const torch::Tensor& n) { return blended_brdf(*this, uv, x, wi, wo, n); };
  return s;
}

}  // namespace den
