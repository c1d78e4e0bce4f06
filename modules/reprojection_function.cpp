#include <den/modules/reprojection_function.h>

#include <den/brdf/microfacet.h>
#include <den/modules/detail/kernels.h>
#include <den/modules/detail/saved_terms.h>
#include <den/util/checks.h>

namespace den {

torch::Tensor ReProjectionFunction::forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& z,
                                            const torch::Tensor& B, const TabulatedSvbrdf& model,
                                            const PreparedObservations& obs) {
  model.check_terms(obs.terms, "reprojection");
  const auto f0 = model.f0();
  check_basis(B, f0, model.options());
  check_finite(B, "B");  // a NaN in B* would spread through every rendered pixel and gradient
  check_finite(z, "z");
  const ShadowTables& st = model.shadow();
  ctx->save_for_backward({z, B, f0, obs.radiance});
  detail::save_terms(ctx->saved_data, obs.terms, st);
  return reprojection_forward(z, B, f0, obs.terms, st, obs.radiance);
}

torch::autograd::variable_list ReProjectionFunction::backward(torch::autograd::AutogradContext* ctx,
                                                              torch::autograd::variable_list grad_outputs) {
  auto saved = ctx->get_saved_variables();
  auto terms = detail::load_terms(ctx->saved_data);
  auto st = detail::load_shadow_tables(ctx->saved_data);
  auto grads = reprojection_backward(grad_outputs[0], saved[0], saved[1], saved[2], terms, st, saved[3],
                                     ctx->needs_input_grad(0), ctx->needs_input_grad(1));
  // One slot per forward argument: z, B, then the constants model and obs.
  return {grads.first, grads.second, torch::Tensor(), torch::Tensor()};
}

torch::Tensor reprojection(const torch::Tensor& z, const TabulatedSvbrdf& model, const PreparedObservations& obs) {
  return ReProjectionFunction::apply(z, model.basis(), model, obs);
}

torch::Tensor reprojection(const torch::Tensor& z, const torch::Tensor& B, const TabulatedSvbrdf& model,
                           const PreparedObservations& obs) {
  return ReProjectionFunction::apply(z, B, model, obs);
}

torch::Tensor render_svbrdf(const torch::Tensor& z, const TabulatedSvbrdf& model, const PreparedObservations& obs) {
  // Points per chunk: bounds the copies of the terms in the model's dtype when obs is in another one.
  constexpr int64_t kChunk = 4096;
  check_shape(z, "z", {obs.n_p(), model.n_c()}, "[n_p, n_c] matching the observations and the model");
  torch::NoGradGuard no_grad;
  const auto zt = z.to(model.dtype());
  if (obs.dtype() == model.dtype()) return reprojection(zt, model, obs);
  std::vector<torch::Tensor> parts;
  for (int64_t s = 0; s < obs.n_p(); s += kChunk) {
    auto idx = torch::arange(s, std::min(obs.n_p(), s + kChunk), torch::kInt64);
    parts.push_back(reprojection(zt.index_select(0, idx), model, obs.select(idx).to(model.dtype())));
  }
  return torch::cat(parts).to(obs.dtype());
}

}  // namespace den
