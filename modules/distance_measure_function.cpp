#include <den/modules/distance_measure_function.h>

#include <den/brdf/microfacet.h>
#include <den/modules/detail/kernels.h>
#include <den/modules/detail/saved_terms.h>
#include <den/util/checks.h>

namespace den {

torch::Tensor DistanceMeasureFunction::forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& B,
                                               const TabulatedSvbrdf& model, const PreparedObservations& obs) {
  model.check_terms(obs.terms, "distance_measure");
  const auto f0 = model.f0();
  check_basis(B, f0, model.options());
  check_finite(B, "B");  // a NaN in B* would spread through every distance and gradient
  const ShadowTables& st = model.shadow();
  ctx->save_for_backward({B, f0, obs.rho_obs, obs.dm_weight});
  detail::save_terms(ctx->saved_data, obs.terms, st);
  return distance_measure_forward(B, f0, obs.terms, st, obs.rho_obs, obs.dm_weight);
}

torch::autograd::variable_list DistanceMeasureFunction::backward(torch::autograd::AutogradContext* ctx,
                                                                 torch::autograd::variable_list grad_outputs) {
  torch::Tensor dB;
  if (ctx->needs_input_grad(0)) {
    auto saved = ctx->get_saved_variables();
    dB = distance_measure_backward(grad_outputs[0], saved[0], saved[1], detail::load_terms(ctx->saved_data),
                                   detail::load_shadow_tables(ctx->saved_data), saved[2], saved[3]);
  }
  // One slot per forward argument: B, then the constants model and obs.
  return {dB, torch::Tensor(), torch::Tensor()};
}

torch::Tensor distance_measure_layer(const TabulatedSvbrdf& model, const PreparedObservations& obs) {
  return DistanceMeasureFunction::apply(model.basis(), model, obs);
}

torch::Tensor distance_measure_layer(const torch::Tensor& B, const TabulatedSvbrdf& model,
                                     const PreparedObservations& obs) {
  return DistanceMeasureFunction::apply(B, model, obs);
}

}  // namespace den
