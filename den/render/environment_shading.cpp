#include <den/render/environment_shading.h>
#include <den/util/tensor_options.h>


#include <ATen/CPUGeneratorImpl.h>

#include <cmath>

namespace den {
namespace {


torch::Tensor dot_rows(const torch::Tensor& a, const torch::Tensor& b) { return (a * b).sum(1); }

}  // namespace

torch::Tensor shade_environment(const EnvironmentMap& map, const WorldBrdf& f, const torch::Tensor& n_in,
                                const torch::Tensor& wo_in, const EnvironmentShadingOptions& o,
                                const EnvironmentVisibility& visibility, const BrdfSampling& sampling) {
  TORCH_CHECK(o.spp() >= 2 && o.spp() % 2 == 0, "shade_environment: spp must be even and >= 2, got ", o.spp());
  TORCH_CHECK(n_in.dim() == 2 && n_in.size(1) == 3 && wo_in.sizes() == n_in.sizes(),
              "shade_environment: n and wo expected [k, 3] each, got ", n_in.sizes(), " and ", wo_in.sizes());
  const int64_t k = n_in.size(0), half = o.spp() / 2;
  auto n = n_in.to(torch::kFloat64), wo = wo_in.to(torch::kFloat64);
  auto gen = at::detail::createCPUGenerator(o.seed());
  // Every point's samples side by side, [k * half]: sample s belongs to point s / half.
  auto point = torch::arange(k, torch::TensorOptions().dtype(torch::kInt64)).repeat_interleave(half);
  auto n_s = n.index_select(0, point), wo_s = wo.index_select(0, point);
  const double n_env = static_cast<double>(half), n_brdf = static_cast<double>(half);
  auto brdf_pdf = [&](const torch::Tensor& wi) {
    return sampling ? sampling.pdf(point, wi, wo_s, n_s).to(torch::kFloat64) : dot_rows(wi, n_s).clamp_min(0.0) / M_PI;
  };
  auto combined_pdf = [&](const torch::Tensor& wi, const torch::Tensor& p_env) {
    return n_env * p_env + n_brdf * brdf_pdf(wi);
  };
  auto contribution = [&](const torch::Tensor& wi, const torch::Tensor& L, const torch::Tensor& p_env) {
    auto cos_i = dot_rows(wi, n_s).clamp_min(0.0);
    auto v = visibility ? visibility(point, wi).to(torch::kFloat64) : torch::ones_like(cos_i);
    auto weight = cos_i * v / combined_pdf(wi, p_env).clamp_min(1e-300);
    return f(point, wi, wo_s, n_s) * L * weight.unsqueeze(1);  // [k * half, 3]
  };
  // Strategy 1: the map.
  auto s = map.sample(torch::rand({k * half, 2}, gen, kF64));
  auto sum = contribution(s.directions, s.radiance, s.pdf);
  // Strategy 2: the BRDF's sampler, or cosine-weighted about n: normalize(n + uniform point on the sphere).
  torch::Tensor wi;
  if (sampling) {
    wi = sampling.sample(point, wo_s, n_s, torch::rand({k * half, 3}, gen, kF64)).to(torch::kFloat64);
  } else {
    auto g = torch::randn({k * half, 3}, gen, kF64);
    auto on_sphere = g / g.norm(2, 1, true).clamp_min(1e-300);
    wi = n_s + on_sphere;
    wi = wi / wi.norm(2, 1, true).clamp_min(1e-300);
  }
  sum = sum + contribution(wi, map.eval(wi), map.pdf(wi));
  return torch::zeros({k, 3}, kF64).index_add_(0, point, sum);
}

WorldBrdf lambertian_brdf(const std::array<double, 3>& albedo) {
  auto rho = torch::tensor({albedo[0], albedo[1], albedo[2]}, kF64) / M_PI;
  return [rho](const torch::Tensor&, const torch::Tensor& wi, const torch::Tensor& wo, const torch::Tensor& n) {
    auto up = (dot_rows(wi, n) > 0) & (dot_rows(wo, n) > 0);
    return rho.unsqueeze(0) * up.to(torch::kFloat64).unsqueeze(1);
  };
}

torch::Tensor environment_reference(const EnvironmentMap& map, const WorldBrdf& f, const torch::Tensor& n_in,
                                    const torch::Tensor& wo_in, int64_t sub) {
  TORCH_CHECK(sub >= 1, "environment_reference: sub must be >= 1, got ", sub);
  const int64_t H = map.height() * sub, W = map.width() * sub, k = n_in.size(0);
  auto n = n_in.to(torch::kFloat64), wo = wo_in.to(torch::kFloat64);
  auto out = torch::zeros({k, 3}, kF64);
  const double dt = M_PI / H, dp = 2 * M_PI / W;
  auto phi = (torch::arange(W, kF64) + 0.5) * dp;
  auto point = torch::arange(k, torch::TensorOptions().dtype(torch::kInt64)).repeat_interleave(W);
  auto n_s = n.index_select(0, point), wo_s = wo.index_select(0, point);
  for (int64_t r = 0; r < H; ++r) {  // a row of directions at a time: k x W evaluations
    const double theta = (r + 0.5) * dt, st = std::sin(theta);
    auto d = torch::stack({st * torch::sin(phi), torch::full_like(phi, std::cos(theta)), st * torch::cos(phi)}, 1);
    auto wi = d.repeat({k, 1});
    auto cos = dot_rows(wi, n_s).clamp_min(0.0).unsqueeze(1);
    auto term = f(point, wi, wo_s, n_s) * map.eval(wi) * cos * (st * dt * dp);
    out.index_add_(0, point, term);
  }
  return out;
}

}  // namespace den
