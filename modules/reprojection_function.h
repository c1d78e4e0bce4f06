#pragma once
// The Re-Projection layer as a torch::autograd::Function with the explicit backward of Eq. 11-12.
#include <den/data/observations.h>
#include <den/model/tabulated_svbrdf.h>

#include <torch/torch.h>

namespace den {

/// I^ [n_p, m, C] = rp(z, B) with gradients for z [n_p, n_c] and B [n_s + 1, n_c, C]. B is the table the
/// gradient flows into: model.basis() (a layer's parameter) or a tensor of its shape. F0, the options and S
/// are the model's, S held at the model's current table (Eq. 11 holds S and F fixed within a step). `obs` must
/// have been prepared with the model's options; its radiance and terms are constants.
class ReProjectionFunction : public torch::autograd::Function<ReProjectionFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& z, const torch::Tensor& B,
                               const TabulatedSvbrdf& model, const PreparedObservations& obs);
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grad_outputs);
};

/// RP of the model's own table: ReProjectionFunction::apply(z, model.basis(), model, obs).
torch::Tensor reprojection(const torch::Tensor& z, const TabulatedSvbrdf& model, const PreparedObservations& obs);

/// RP with the gradient taken for B (see ReProjectionFunction).
torch::Tensor reprojection(const torch::Tensor& z, const torch::Tensor& B, const TabulatedSvbrdf& model,
                           const PreparedObservations& obs);

/// I^ without gradients, chunk by chunk in the model's dtype: the render path of a fitted SVBRDF (scoring,
/// outputs, den eval). z [n_p, n_c]; obs in any floating dtype; returns obs's dtype.
torch::Tensor render_svbrdf(const torch::Tensor& z, const TabulatedSvbrdf& model, const PreparedObservations& obs);

}  // namespace den
