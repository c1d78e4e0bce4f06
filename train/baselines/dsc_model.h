#pragma once
// DSC's fitted SVBRDF (train/baselines/dsc.h fits it): hard clusters, one parametric Cook-Torrance BRDF each
// (den/brdf/cook_torrance.h: the normalised Beckmann NDF, its exact Smith G1, Schlick's F),
//   rho(i, o) = k_d / pi + k_s D(theta_h; alpha) G1(i) G1(o) F(i.h; F0) / (4 (i.n)(o.n)),
// k_d and k_s per cluster and channel, alpha and F0 per cluster.
#include <den/train/fitted_svbrdf.h>

#include <array>

namespace den {

/// The clusters' parameters, float64: kd, ks [n_c, C] (>= 0), alpha [n_c] (> 0), f0 [n_c].
struct CookTorranceClusters {
  torch::Tensor kd, ks;
  torch::Tensor alpha, f0;
  int64_t n_c() const { return alpha.size(0); }
};

/// I^ [n_p, m, C] (float64) of the clusters gathered per point by `labels` [n_p]; cos the four cosines
/// (i.n, o.n, h.n, i.h), each [n_p, m] float64; R the radiance L (i.n) M [n_p, m, C] float64.
torch::Tensor render_clusters(const torch::Tensor& labels, const CookTorranceClusters& p,
                              const std::array<torch::Tensor, 4>& cos, const torch::Tensor& R);

/// The fit of `labels` (int64 [n_p] in [0, n_c)) over `params`.
std::unique_ptr<FittedSvbrdf> make_dsc_fit(torch::Tensor labels, CookTorranceClusters params);

/// Rebuild a DSC fit from FittedSvbrdf::state(): "labels" int64 [n_p] in [0, n_c), "kd" [n_c, C] and "ks"
/// [n_c, C] (>= 0), "alpha" [n_c] (> 0), "f0" [n_c]; C = 1 or 3. Throws naming the field that is missing or
/// has the wrong shape.
std::unique_ptr<FittedSvbrdf> load_dsc(const std::map<std::string, torch::Tensor>& state);

}  // namespace den
