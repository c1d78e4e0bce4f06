#pragma once
// The Distance-Measure layer (Eq. 9) as a torch::autograd::Function, with its explicit backward for B*
// (used by the trainable-DM variant; by default DM's B* is a non-trained copy).
#include <den/brdf/microfacet.h>

#include <torch/torch.h>

namespace den {

/// d [n_p, n_c] = dm(B) with a gradient for B* [n_s + 1, n_c, C]; f0, rho_obs, dm_weight, terms and tables are
/// constants. S and F come from the detached B*, as in RP.
class DistanceMeasureFunction : public torch::autograd::Function<DistanceMeasureFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& B, const torch::Tensor& f0,
                               const torch::Tensor& rho_obs, const torch::Tensor& dm_weight,
                               const ObservationTerms& terms, const BrdfTables& tables);
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grad_outputs);
};

torch::Tensor distance_measure_layer(const torch::Tensor& B, const torch::Tensor& f0, const torch::Tensor& rho_obs,
                                     const torch::Tensor& dm_weight, const ObservationTerms& terms,
                                     const BrdfTables& tables);

}  // namespace den
