#pragma once
// The Distance-Measure layer (Eq. 9) as a torch::autograd::Function, with its explicit backward for B*
// (used by the trainable-DM variant; by default DM's B* is a non-trained copy).
#include <den/data/observations.h>
#include <den/model/tabulated_svbrdf.h>

#include <torch/torch.h>

namespace den {

/// d [n_p, n_c] = dm(B) with a gradient for B [n_s + 1, n_c, C] (model.basis() or a tensor of its shape); F0,
/// the options and S are the model's (S held, as in RP); obs's rho_obs, dm_weight and terms are constants.
class DistanceMeasureFunction : public torch::autograd::Function<DistanceMeasureFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& B,
                               const TabulatedSvbrdf& model, const PreparedObservations& obs);
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grad_outputs);
};

/// DM of the model's own table.
torch::Tensor distance_measure_layer(const TabulatedSvbrdf& model, const PreparedObservations& obs);
/// DM with the gradient taken for B (see DistanceMeasureFunction).
torch::Tensor distance_measure_layer(const torch::Tensor& B, const TabulatedSvbrdf& model,
                                     const PreparedObservations& obs);

}  // namespace den
