#pragma once
// Importance sampling of a fitted model's reflectance lobe, for the environment estimator's BRDF strategy
// (den/render/environment_shading.h). Per point, a one-sample mixture of two densities:
//   - the specular lobe: a basis c drawn with probability w_c = z_c k_s,c / sum_c' z_c' k_s,c' (k_s = q . D, the
//     lobe's weight in the blend, channels averaged), then a half vector h from that basis's tabulated NDF,
//     theta_h from a piecewise-constant density over kBins bins of u = sqrt(2 theta_h / pi) proportional to
//     D(theta_h) cos(theta_h) sin(theta_h) (D as the table interpolates it, at the bin's midpoint), uniform within
//     the bin in theta_h, phi_h uniform; then i = 2 (o.h) h - o, the mirror of o about h;
//   - cosine-weighted hemisphere sampling about n (the diffuse lobe), pdf (i.n) / pi,
// taken with probabilities p_s and 1 - p_s, p_s = S / (S + K) clamped to [0.1, 0.9], S = sum_c z_c k_s,c and
// K = sum_c z_c k_d,c (channels averaged): the clamp keeps both strategies alive for MIS.
// The density is exactly that of the sampler (not of D itself): with h's solid-angle density
//   p_h(h) = P(bin of theta_h) / (dtheta_bin 2 pi sin theta_h)
// and the reflection's Jacobian 1 / (4 |o.h|), p(i) = p_s sum_c w_c p_h,c(h) / (4 |o.h|) + (1 - p_s) (i.n)^+ / pi,
// so an estimate weighted by it is unbiased whatever the table.
#include <den/model/tabulated_svbrdf.h>

namespace den {

class TabulatedLobeSampler {
 public:
  /// Bins of the theta_h densities.
  static constexpr int64_t kBins = 512;

  /// The model must be general (den/render/tabulated_surface.h: relightable_model).
  explicit TabulatedLobeSampler(const TabulatedSvbrdf& model);

  /// Directions i [k, 3] float64 for points of weights z [k, n_c], unit wo and n [k, 3], uniforms u [k, 3] in
  /// [0, 1). A direction may fall below the horizon (its contribution is then 0).
  torch::Tensor sample(const torch::Tensor& z, const torch::Tensor& wo, const torch::Tensor& n, const torch::Tensor& u) const;

  /// The solid-angle density [k] float64 of `sample` at directions wi [k, 3], over the whole sphere (the lobe's
  /// mirrored directions can fall below n's horizon, where f is 0; the density there is still reported).
  torch::Tensor pdf(const torch::Tensor& z, const torch::Tensor& wi, const torch::Tensor& wo, const torch::Tensor& n) const;

 private:
  /// Per point: the basis probabilities w [k, n_c] and p_s [k].
  std::pair<torch::Tensor, torch::Tensor> mixture(const torch::Tensor& z) const;

  torch::Tensor ks_, kd_;      ///< [n_c] float64: k_s and k_d per basis, channels averaged
  torch::Tensor bin_prob_;     ///< [n_c, kBins] float64: P(bin) per basis (rows sum to 1)
  torch::Tensor bin_cdf_;      ///< [n_c, kBins] float64: inclusive cumulative sums
  torch::Tensor bin_theta_;    ///< [kBins + 1] float64: the bins' theta_h edges
};

}  // namespace den
