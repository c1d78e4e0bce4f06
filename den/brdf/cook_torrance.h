#pragma once
// The parametric Cook-Torrance model of den's DSC baseline (train/baselines/dsc.h): the normalised Beckmann NDF of
// den::beckmann_ndf, its exact Smith masking G1 (the erf form) and Schlick's Fresnel, in terms of the cosines
// den's observation tensor P carries.
#include <torch/torch.h>

#include <array>

namespace den {

/// The Cook-Torrance specular factor per unit k_s, D G1(i) G1(o) F / (4 (i.n)(o.n)), in the stable form
/// D (G1(i) / (i.n)) (G1(o) / (o.n)) F / 4 that stays finite at i.n = 0 or o.n = 0 (G1 / cos -> finite).
/// cos_i, cos_o, cos_h, cos_d (= i.h): cosines, any common broadcastable shape, floating, clamped to [0, 1]
/// here; alpha (> 0) and f0 broadcast against them. Returns the broadcast shape, dtype of cos_i.
torch::Tensor cook_torrance_specular(const torch::Tensor& cos_i, const torch::Tensor& cos_o,
                                     const torch::Tensor& cos_h, const torch::Tensor& cos_d,
                                     const torch::Tensor& alpha, const torch::Tensor& f0);

/// The moments of the lobe b = cook_torrance_specular(.., F0 = 1) (F = 1) against per-observation weights, for
/// every alpha of `alphas` [G]: out[g] = [sum_j b_gj w1[j, :], sum_j b_gj^2 w2[j, :]], shape [G, K1 + K2].
/// cos_i, cos_o, cos_h [n]; w1 [n, K1], w2 [n, K2]; all float64 on the CPU. DSC's inner loop (its normal
/// equations for many roughness values over one cluster's observations), fused: no [G, n] temporary.
/// Deterministic: the same sums in the same order whatever the thread count.
torch::Tensor cook_torrance_lobe_moments(const torch::Tensor& cos_i, const torch::Tensor& cos_o,
                                        const torch::Tensor& cos_h, const torch::Tensor& alphas,
                                        const torch::Tensor& w1, const torch::Tensor& w2);

/// Squared error of every point under each of K Cook-Torrance BRDFs: out[k, p] = sum over p's observations j
/// and channels of ((kd[k] / pi + ks[k] spec_k(p, j)) R[p, j] - Y[p, j])^2, spec_k the factor of
/// cook_torrance_specular with alpha[k] and f0[k]. cos: (i.n, o.n, h.n, i.h), each float64 [n_p, m]; R (the
/// radiance factor, 0 where masked) and Y (the target, 0 where masked) float64 [n_p, m, C]; kd, ks [K, C];
/// alpha, f0 [K]. Returns float64 [K, n_p]; deterministic at any thread count. DSC's reassignment, fused.
torch::Tensor cook_torrance_point_sse(const std::array<torch::Tensor, 4>& cos, const torch::Tensor& R,
                                      const torch::Tensor& Y, const torch::Tensor& kd, const torch::Tensor& ks,
                                      const torch::Tensor& alpha, const torch::Tensor& f0);

/// The four cosines (i.n, o.n, h.n, i.h) of P [.., 4], or of a co-located P [.., 1] (i = o = h: o.n = h.n = i.n,
/// i.h = 1). Each has P's shape without the last dimension.
std::array<torch::Tensor, 4> dsc_cosines(const torch::Tensor& P);

}  // namespace den
