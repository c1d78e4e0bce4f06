#pragma once
// CPU kernels of the two custom layers (plain functions; the autograd glue is in *_function.h).
// Forward and the explicit backward of Eq. 11: S and F are held fixed, given through `st` (the shadow tables of
// the detached B*). Shapes: z [n_p, n_c], B [n_s + 1, n_c, C], f0 [n_c], radiance / rho_obs / grad [n_p, m, C],
// dm_weight [n_p, m]. float32 or float64; z, B and the per-observation tensors share one dtype.
#include <den/brdf/microfacet.h>

namespace den {

/// I^ [n_p, m, C] = radiance * sum_c z_c rho_c.
torch::Tensor reprojection_forward(const torch::Tensor& z, const torch::Tensor& B, const torch::Tensor& f0,
                                   const ObservationTerms& terms, const ShadowTables& st,
                                   const torch::Tensor& radiance);

/// Gradients (dz [n_p, n_c], dB [n_s + 1, n_c, C]) from grad_out = dLoss/dI^ [n_p, m, C]; a gradient that is
/// not needed is returned undefined and not computed.
std::pair<torch::Tensor, torch::Tensor> reprojection_backward(const torch::Tensor& grad_out, const torch::Tensor& z,
                                                              const torch::Tensor& B, const torch::Tensor& f0,
                                                              const ObservationTerms& terms, const ShadowTables& st,
                                                              const torch::Tensor& radiance, bool need_z,
                                                              bool need_B);

/// Eq. 10's sum of squared errors of I^ over the observations `counted` (bool [n_p, m]: valid and scored), and
/// from the same pass its gradients dz [n_p, n_c] and dB [n_s + 1, n_c, C] (Eq. 11; undefined where not
/// needed). target [n_p, m, C] is I. The sum is accumulated in float64 and returned 0-d in B's dtype.
struct ReprojectionSse {
  torch::Tensor sse, dz, dB;
};
ReprojectionSse reprojection_sse(const torch::Tensor& z, const torch::Tensor& B, const torch::Tensor& f0,
                                 const ObservationTerms& terms, const ShadowTables& st, const torch::Tensor& radiance,
                                 const torch::Tensor& target, const torch::Tensor& counted, bool need_z,
                                 bool need_B);

/// Eq. 9: d [n_p, n_c].
torch::Tensor distance_measure_forward(const torch::Tensor& B, const torch::Tensor& f0, const ObservationTerms& terms,
                                       const ShadowTables& st, const torch::Tensor& rho_obs,
                                       const torch::Tensor& dm_weight);

/// dB [n_s + 1, n_c, C] from grad_out = dLoss/dd [n_p, n_c].
torch::Tensor distance_measure_backward(const torch::Tensor& grad_out, const torch::Tensor& B,
                                        const torch::Tensor& f0, const ObservationTerms& terms,
                                        const ShadowTables& st, const torch::Tensor& rho_obs,
                                        const torch::Tensor& dm_weight);

}  // namespace den
