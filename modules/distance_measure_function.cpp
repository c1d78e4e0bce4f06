#include <modules/distance_measure_function.h>

#include <modules/kernels.h>
#include <modules/saved_terms.h>

namespace den {

torch::Tensor DistanceMeasureFunction::forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& B,
                                               const torch::Tensor& f0, const torch::Tensor& rho_obs,
                                               const torch::Tensor& dm_weight, const ObservationTerms& terms,
                                               const BrdfTables& tables) {
  const auto st = detail::held_shadow_tables(B, f0, terms, tables);
  ctx->save_for_backward({B, f0, rho_obs, dm_weight});
  detail::save_terms(ctx->saved_data, terms, st);
  return distance_measure_forward(B, f0, terms, st, rho_obs, dm_weight);
}

torch::autograd::variable_list DistanceMeasureFunction::backward(torch::autograd::AutogradContext* ctx,
                                                                 torch::autograd::variable_list grad_outputs) {
  torch::Tensor dB;
  if (ctx->needs_input_grad(0)) {
    auto saved = ctx->get_saved_variables();
    dB = distance_measure_backward(grad_outputs[0], saved[0], saved[1], detail::load_terms(ctx->saved_data),
                                   detail::load_shadow_tables(ctx->saved_data), saved[2], saved[3]);
  }
  // One slot per forward argument: B, then the constants f0, rho_obs, dm_weight, terms, tables.
  return {dB, torch::Tensor(), torch::Tensor(), torch::Tensor(), torch::Tensor(), torch::Tensor()};
}

torch::Tensor distance_measure_layer(const torch::Tensor& B, const torch::Tensor& f0, const torch::Tensor& rho_obs,
                                     const torch::Tensor& dm_weight, const ObservationTerms& terms,
                                     const BrdfTables& tables) {
  return DistanceMeasureFunction::apply(B, f0, rho_obs, dm_weight, terms, tables);
}

}  // namespace den
