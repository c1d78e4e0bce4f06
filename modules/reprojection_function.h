#pragma once
// The Re-Projection layer as a torch::autograd::Function with the explicit backward of Eq. 11-12.
#include <den/brdf/microfacet.h>

#include <torch/torch.h>

namespace den {

/// I^ = rp(z, B) with gradients for z [n_p, n_c] and B* [n_s + 1, n_c, C]; f0, radiance, terms and tables are
/// constants. S and F are computed from the detached B* (Eq. 11 holds them fixed within a step).
class ReProjectionFunction : public torch::autograd::Function<ReProjectionFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& z, const torch::Tensor& B,
                               const torch::Tensor& f0, const torch::Tensor& radiance, const ObservationTerms& terms,
                               const BrdfTables& tables);
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grad_outputs);
};

/// Convenience: ReProjectionFunction::apply.
torch::Tensor reprojection(const torch::Tensor& z, const torch::Tensor& B, const torch::Tensor& f0,
                           const torch::Tensor& radiance, const ObservationTerms& terms, const BrdfTables& tables);

}  // namespace den
