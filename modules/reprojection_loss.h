#pragma once
// RP fused with Eq. 10's squared error, as a torch::autograd::Function: the training step's loss and its Eq. 11
// gradients for z and B from one evaluation of the bases per scored observation, without forming I^ (which
// ReProjectionFunction + squared_error would render, keep and read three more times).
#include <den/data/observations.h>
#include <den/model/tabulated_svbrdf.h>
#include <den/modules/loss.h>

#include <torch/torch.h>

namespace den {

/// sse (0-d, B's dtype) = sum over the observations `counted` (bool [n_p, m]) and channels of
/// (rp(z, B) - I)^2, with gradients for z [n_p, n_c] and B [n_s + 1, n_c, C], S held at the model's table (as
/// ReProjectionFunction). The gradients are formed in the forward, for whichever of z and B requires them, and
/// scaled by the upstream gradient in the backward.
class ReProjectionLossFunction : public torch::autograd::Function<ReProjectionLossFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& z, const torch::Tensor& B,
                               const TabulatedSvbrdf& model, const PreparedObservations& obs,
                               const torch::Tensor& counted);
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grad_outputs);
};

/// squared_error(reprojection(z, model, obs), obs, scored), computed fused: the same sum and count, and the
/// same gradients for z and the model's B up to rounding. `scored` (bool [n_p, m], optional) as in
/// squared_error.
SquaredError reprojection_squared_error(const torch::Tensor& z, const TabulatedSvbrdf& model,
                                        const PreparedObservations& obs, const torch::Tensor& scored = {});

}  // namespace den
