#pragma once
// Outgoing radiance under an environment map (docs/design.md 9):
//   L_o(x, o) = integral over the sphere of f(i, o) L_env(i) V(x, i) max(i.n, 0) d omega_i,
// estimated per point by multiple importance sampling (Veach 1997, balance heuristic) of two strategies with
// spp / 2 samples each: the map's own importance sampling (den/render/environment_map.h) and cosine-weighted
// hemisphere sampling around n (pdf (i.n) / pi; drawn as normalize(n + s) with s uniform on the unit sphere,
// which is exactly cosine-distributed). A sample i of strategy a contributes
//   f L V (i.n) / (n_a p_a(i)) * n_a p_a(i) / (n_env p_env(i) + n_cos p_cos(i)) = f L V (i.n) / sum_b n_b p_b(i),
// summed over both strategies' samples. The estimate is unbiased for any f; the cosine strategy carries
// diffuse lobes and dim, wide maps, the map strategy small bright sources (a sun). Given a BrdfSampling (a fitted
// model's lobe sampler, den/render/lobe_sampling.h), it replaces cosine sampling as the second strategy, with its
// own density in the sum, so that glossy lobes under wide bright maps are sampled where they reflect.
#include <den/render/environment_map.h>

#include <torch/torch.h>

#include <functional>

namespace den {

/// f(i, o) at the points `point` [k] int64 (indices of the shaded points, for spatially varying BRDFs), for
/// world-space unit directions wi, wo [k, 3] and the points' unit normals n [k, 3] (float64): [k, 3] float64 RGB,
/// 1/sr, the cosine not included.
using WorldBrdf = std::function<torch::Tensor(const torch::Tensor& point, const torch::Tensor& wi,
                                              const torch::Tensor& wo, const torch::Tensor& n)>;
/// V for points' indices [k] int64 and directions [k, 3] float64: [k] float64 in [0, 1] (a shadow-ray query).
using EnvironmentVisibility = std::function<torch::Tensor(const torch::Tensor& point, const torch::Tensor& wi)>;

/// The second strategy's sampler: directions [k, 3] for points' indices [k], their wo and n [k, 3] and uniforms
/// u [k, 3] in [0, 1); and the solid-angle density [k] of that sampler at any directions wi.
struct BrdfSampling {
  std::function<torch::Tensor(const torch::Tensor& point, const torch::Tensor& wo, const torch::Tensor& n,
                              const torch::Tensor& u)>
      sample;
  std::function<torch::Tensor(const torch::Tensor& point, const torch::Tensor& wi, const torch::Tensor& wo,
                              const torch::Tensor& n)>
      pdf;
  explicit operator bool() const { return sample && pdf; }
};

struct EnvironmentShadingOptions {
  EnvironmentShadingOptions() = default;
  /// Samples per point, even and >= 2: half from the map, half cosine-weighted.
  TORCH_ARG(int64_t, spp) = 64;
  TORCH_ARG(uint64_t, seed) = 0;
};

/// L_o at k points: normals n [k, 3] and directions to the viewer wo [k, 3] (unit). `visibility` empty: V = 1;
/// `sampling` empty: cosine sampling. Returns [k, 3] float64. Throws c10::Error for a bad spp or shapes.
torch::Tensor shade_environment(const EnvironmentMap& map, const WorldBrdf& f, const torch::Tensor& n,
                                const torch::Tensor& wo, const EnvironmentShadingOptions& options = {},
                                const EnvironmentVisibility& visibility = {}, const BrdfSampling& sampling = {});

/// A Lambertian f = albedo / pi (RGB), 0 where i or o is below n's horizon: the white furnace's BRDF.
WorldBrdf lambertian_brdf(const std::array<double, 3>& albedo);

/// The same integral without Monte Carlo (no visibility), the reference the estimator is held against: a midpoint
/// rule over the map's pixels, sub x sub directions inside each, f L (i.n) d omega summed. n, wo [k, 3] unit;
/// returns [k, 3] float64. Cost: k * H * W * sub^2 BRDF evaluations.
torch::Tensor environment_reference(const EnvironmentMap& map, const WorldBrdf& f, const torch::Tensor& n,
                                    const torch::Tensor& wo, int64_t sub = 1);

}  // namespace den
