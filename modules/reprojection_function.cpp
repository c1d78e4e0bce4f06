#include <modules/reprojection_function.h>

#include <den/util/checks.h>
#include <modules/kernels.h>
#include <modules/saved_terms.h>

namespace den {

torch::Tensor ReProjectionFunction::forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& z,
                                            const torch::Tensor& B, const torch::Tensor& f0,
                                            const torch::Tensor& radiance, const ObservationTerms& terms,
                                            const BrdfTables& tables) {
  const auto st = detail::held_shadow_tables(B, f0, terms, tables);
  check_finite(z, "z");
  ctx->save_for_backward({z, B, f0, radiance});
  detail::save_terms(ctx->saved_data, terms, st);
  return reprojection_forward(z, B, f0, terms, st, radiance);
}

torch::autograd::variable_list ReProjectionFunction::backward(torch::autograd::AutogradContext* ctx,
                                                              torch::autograd::variable_list grad_outputs) {
  auto saved = ctx->get_saved_variables();
  auto terms = detail::load_terms(ctx->saved_data);
  auto st = detail::load_shadow_tables(ctx->saved_data);
  auto grads = reprojection_backward(grad_outputs[0], saved[0], saved[1], saved[2], terms, st, saved[3],
                                     ctx->needs_input_grad(0), ctx->needs_input_grad(1));
  // One slot per forward argument: z, B, then the constants f0, radiance, terms, tables.
  return {grads.first, grads.second, torch::Tensor(), torch::Tensor(), torch::Tensor(), torch::Tensor()};
}

torch::Tensor reprojection(const torch::Tensor& z, const torch::Tensor& B, const torch::Tensor& f0,
                           const torch::Tensor& radiance, const ObservationTerms& terms, const BrdfTables& tables) {
  return ReProjectionFunction::apply(z, B, f0, radiance, terms, tables);
}

}  // namespace den
