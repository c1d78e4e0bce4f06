#include <den/render/lobe_sampling.h>
#include <den/util/tensor_options.h>

#include <den/brdf/ndf_table.h>
#include <den/render/mesh_render.h>

#include <cmath>

namespace den {
namespace {

// The lobe and cosine strategies both stay in use for MIS: neither share falls below 10 %.
constexpr double kMinShare = 0.1;

torch::Tensor dot3(const torch::Tensor& a, const torch::Tensor& b) { return (a * b).sum(1); }

torch::Tensor unit(const torch::Tensor& v) { return v / v.norm(2, 1, true).clamp_min(1e-300); }

}  // namespace

TabulatedLobeSampler::TabulatedLobeSampler(const TabulatedSvbrdf& model) {
  TORCH_CHECK(model.defined() && !model.options().colocated(), "TabulatedLobeSampler: a general model expected");
  const int64_t n_s = model.n_s();
  auto D = model.ndf().detach().to(torch::kFloat64).mean(2);  // [n_s, n_c], channels averaged
  ks_ = torch::matmul(specular_weights(n_s).unsqueeze(0), D).squeeze(0);  // q . D per basis
  kd_ = model.kd().detach().to(torch::kFloat64).mean(1);
  // Bins uniform in u = sqrt(2 theta / pi) (the table's own spacing, refined), theta = (pi / 2) u^2.
  auto u_edges = torch::linspace(0.0, 1.0, kBins + 1, kF64);
  bin_theta_ = 0.5 * M_PI * u_edges.square();
  auto u_mid = (u_edges.slice(0, 0, kBins) + u_edges.slice(0, 1)) / 2;
  auto theta_mid = 0.5 * M_PI * u_mid.square();
  auto d_theta = bin_theta_.slice(0, 1) - bin_theta_.slice(0, 0, kBins);
  auto lookup = ndf_lookup(torch::cos(theta_mid), n_s);
  auto D_mid = interpolate_table(D, lookup);  // [kBins, n_c]
  auto mass = (D_mid.clamp_min(0.0) * (torch::cos(theta_mid) * torch::sin(theta_mid) * d_theta).unsqueeze(1)).t();
  // A basis without a lobe (D = 0) samples uniformly in theta: never used, its w_c is 0.
  auto total = mass.sum(1, true);
  bin_prob_ = torch::where(total > 0, mass / total.clamp_min(1e-300), torch::full_like(mass, 1.0 / kBins));
  bin_cdf_ = bin_prob_.cumsum(1);
  bin_cdf_.select(1, kBins - 1).fill_(1.0);
}

std::pair<torch::Tensor, torch::Tensor> TabulatedLobeSampler::mixture(const torch::Tensor& z) const {
  auto zs = z.to(torch::kFloat64).clamp_min(0.0);
  auto spec = zs * ks_.unsqueeze(0);  // [k, n_c]
  auto S = spec.sum(1), K = (zs * kd_.unsqueeze(0)).sum(1);
  auto w = torch::where(S.unsqueeze(1) > 0, spec / S.clamp_min(1e-300).unsqueeze(1),
                        torch::full_like(spec, 1.0 / static_cast<double>(spec.size(1))));
  auto p_s = (S / (S + K).clamp_min(1e-300)).clamp(kMinShare, 1.0 - kMinShare);
  return {w, p_s};
}

torch::Tensor TabulatedLobeSampler::sample(const torch::Tensor& z, const torch::Tensor& wo_in, const torch::Tensor& n_in,
                                           const torch::Tensor& u) const {
  auto wo = wo_in.to(torch::kFloat64), n = n_in.to(torch::kFloat64);
  auto [w, p_s] = mixture(z);
  // One uniform picks the strategy and is reused, rescaled, for the basis (the two choices are nested).
  auto u0 = u.select(1, 0).to(torch::kFloat64);
  auto lobe = u0 < p_s;
  auto u_basis = torch::where(lobe, u0 / p_s, (u0 - p_s) / (1 - p_s)).clamp(0.0, 1.0 - 1e-12).contiguous();
  auto c = torch::searchsorted(w.cumsum(1), u_basis.unsqueeze(1), false, true).squeeze(1).clamp_max(w.size(1) - 1);
  // theta's bin by inverse CDF, per basis (one row of kBins each; no [k, kBins] copy).
  auto u1 = u.select(1, 1).to(torch::kFloat64).contiguous();
  auto bin = torch::zeros({u1.size(0)}, torch::kInt64);
  for (int64_t b = 0; b < bin_cdf_.size(0); ++b) {
    auto idx = (c == b).nonzero().squeeze(1);
    if (idx.numel() == 0) continue;
    bin.index_copy_(0, idx, torch::searchsorted(bin_cdf_[b], u1.index_select(0, idx), false, true).clamp_max(kBins - 1));
  }
  auto flat = c * kBins + bin;
  auto p_bin = bin_prob_.reshape(-1).index_select(0, flat);
  auto lo = bin_cdf_.reshape(-1).index_select(0, flat) - p_bin;  // the CDF below the bin
  auto frac = ((u1 - lo) / p_bin.clamp_min(1e-300)).clamp(0.0, 1.0);
  auto theta = bin_theta_.index_select(0, bin) + frac * (bin_theta_.index_select(0, bin + 1) - bin_theta_.index_select(0, bin));
  auto phi = 2 * M_PI * u.select(1, 2).to(torch::kFloat64);
  auto [t, b] = tangent_frame(n);
  auto st = torch::sin(theta);
  auto h = unit(t * (st * torch::cos(phi)).unsqueeze(1) + b * (st * torch::sin(phi)).unsqueeze(1) +
                n * torch::cos(theta).unsqueeze(1));
  // A half vector facing away from o has no mirror direction: that sample is spent (returned as -n, below the
  // horizon, where f is 0), which leaves the density of the others as pdf() states it.
  auto o_h = dot3(wo, h).unsqueeze(1);
  auto mirror = torch::where(o_h > 0, 2 * o_h * h - wo, -n);
  // The cosine strategy: normalize(n + a uniform point on the sphere), from the same two uniforms.
  auto zc = 1 - 2 * u1, r = (1 - zc.square()).clamp_min(0.0).sqrt();
  auto on_sphere = torch::stack({r * torch::cos(phi), r * torch::sin(phi), zc}, 1);
  auto cosine = unit(n + on_sphere);
  return torch::where(lobe.unsqueeze(1), mirror, cosine);
}

torch::Tensor TabulatedLobeSampler::pdf(const torch::Tensor& z, const torch::Tensor& wi_in, const torch::Tensor& wo_in,
                                        const torch::Tensor& n_in) const {
  auto wi = wi_in.to(torch::kFloat64), wo = wo_in.to(torch::kFloat64), n = n_in.to(torch::kFloat64);
  auto [w, p_s] = mixture(z);
  auto cos_i = dot3(wi, n);
  auto h = unit(wi + wo);
  auto cos_h = dot3(h, n).clamp(-1.0, 1.0);
  auto o_h = dot3(wo, h).abs();
  auto theta = torch::acos(cos_h.clamp(0.0, 1.0));
  auto bin = (torch::sqrt(theta / (0.5 * M_PI)) * kBins).floor().clamp(0, kBins - 1).to(torch::kInt64);
  auto d_theta = bin_theta_.index_select(0, bin + 1) - bin_theta_.index_select(0, bin);
  auto p_bin = bin_prob_.index_select(1, bin).t();  // [k, n_c]
  auto p_h = (w * p_bin).sum(1) / (d_theta * 2 * M_PI * torch::sin(theta)).clamp_min(1e-300);
  auto lobe = torch::where((cos_h > 0) & (o_h > 0), p_h / (4 * o_h).clamp_min(1e-300), torch::zeros_like(p_h));
  auto cosine = cos_i.clamp_min(0.0) / M_PI;
  return p_s * lobe + (1 - p_s) * cosine;
}

}  // namespace den
