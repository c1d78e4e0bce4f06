#include <den/render/tabulated_surface.h>

#include <den/brdf/microfacet.h>
#include <den/data/geometry.h>
#include <den/render/lobe_sampling.h>

#include <memory>

namespace den {
namespace {

/// sum_c z_c rho_c at world directions: z, wi, wo, n [k, ...] float64 row-aligned -> [k, 3].
torch::Tensor blend(const TabulatedSvbrdf& m, const torch::Tensor& z, const torch::Tensor& wi, const torch::Tensor& wo,
                    const torch::Tensor& n) {
  auto P = cosines_from_directions(n, wi, wo);  // [k, 4]
  auto up = (P.select(1, 0) > 0) & (P.select(1, 1) > 0);
  auto terms = make_observation_terms(P.clamp(0.0, 1.0).unsqueeze(1), m.options());
  auto rho_c = eval_bases(m, terms).squeeze(1);         // [k, n_c, C]
  auto f = (rho_c * z.unsqueeze(2)).sum(1);             // [k, C]
  if (f.size(1) == 1) f = f.expand({-1, 3});
  return f * up.to(torch::kFloat64).unsqueeze(1);
}

void check_general(const TabulatedSvbrdf& model, const char* who) {
  TORCH_CHECK(model.defined(), who, ": the model is empty");
  TORCH_CHECK(!model.options().colocated(), who, ": the model is the co-located reduction (it knows only i = o); ",
              "relighting needs its general form (relightable_model)");
}

}  // namespace

TabulatedSvbrdf relightable_model(const TabulatedSvbrdf& model, bool* extrapolated) {
  const bool colocated = model.options().colocated();
  if (extrapolated) *extrapolated = colocated;
  auto options = model.options();
  if (colocated) options = options.colocated(false).fresnel(false);
  TabulatedSvbrdf m(model.basis().detach().to(torch::kFloat64).clone(), model.f0().to(torch::kFloat64), options,
                    "relightable_model");
  m.tables();
  m.shadow();
  return m;
}

WorldBrdf tabulated_brdf(const TabulatedSvbrdf& model, const torch::Tensor& z_in) {
  check_general(model, "tabulated_brdf");
  TORCH_CHECK(z_in.dim() == 2 && z_in.size(1) == model.n_c(), "tabulated_brdf: z expected [k, ", model.n_c(),
              "], got ", z_in.sizes());
  auto z = z_in.to(torch::kFloat64);
  auto m = relightable_model(model);
  return [m, z](const torch::Tensor& point, const torch::Tensor& wi, const torch::Tensor& wo, const torch::Tensor& n) {
    return blend(m, z.index_select(0, point), wi, wo, n);
  };
}

SurfaceBrdf tabulated_surface(const TabulatedSvbrdf& model, const TextureMap& weights) {
  check_general(model, "tabulated_surface");
  TORCH_CHECK(weights.defined() && weights.channels() == model.n_c(), "tabulated_surface: the weight texture has ",
              weights.channels(), " channels; the model has n_c = ", model.n_c());
  auto m = relightable_model(model);
  return [m, weights](const torch::Tensor& uv, const torch::Tensor&, const torch::Tensor& wi, const torch::Tensor& wo,
                      const torch::Tensor& n) { return blend(m, weights.sample(uv), wi, wo, n); };
}

BrdfSampling tabulated_sampling(const TabulatedSvbrdf& model, const torch::Tensor& z_in) {
  check_general(model, "tabulated_sampling");
  auto sampler = std::make_shared<const TabulatedLobeSampler>(model);
  auto z = z_in.to(torch::kFloat64);
  BrdfSampling s;
  s.sample = [sampler, z](const torch::Tensor& point, const torch::Tensor& wo, const torch::Tensor& n, const torch::Tensor& u) {
    return sampler->sample(z.index_select(0, point), wo, n, u);
  };
  s.pdf = [sampler, z](const torch::Tensor& point, const torch::Tensor& wi, const torch::Tensor& wo, const torch::Tensor& n) {
    return sampler->pdf(z.index_select(0, point), wi, wo, n);
  };
  return s;
}

SurfaceSampling tabulated_surface_sampling(const TabulatedSvbrdf& model, const TextureMap& weights) {
  check_general(model, "tabulated_surface_sampling");
  auto sampler = std::make_shared<const TabulatedLobeSampler>(model);
  SurfaceSampling s;
  s.sample = [sampler, weights](const torch::Tensor& uv, const torch::Tensor&, const torch::Tensor& wo,
                                const torch::Tensor& n, const torch::Tensor& u) {
    return sampler->sample(weights.sample(uv), wo, n, u);
  };
  s.pdf = [sampler, weights](const torch::Tensor& uv, const torch::Tensor&, const torch::Tensor& wi,
                             const torch::Tensor& wo, const torch::Tensor& n) {
    return sampler->pdf(weights.sample(uv), wi, wo, n);
  };
  return s;
}

}  // namespace den
