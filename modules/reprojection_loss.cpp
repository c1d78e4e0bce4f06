#include <den/modules/reprojection_loss.h>

#include <den/brdf/microfacet.h>
#include <den/modules/detail/kernels.h>
#include <den/util/checks.h>

namespace den {

torch::Tensor ReProjectionLossFunction::forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& z,
                                                const torch::Tensor& B, const TabulatedSvbrdf& model,
                                                const PreparedObservations& obs, const torch::Tensor& counted) {
  model.check_terms(obs.terms, "reprojection loss");
  const auto f0 = model.f0();
  check_finite(B, "B");
  check_finite(z, "z");
  auto r = reprojection_sse(z, B, f0, obs.terms, model.shadow(), obs.radiance, obs.target, counted,
                            z.requires_grad(), B.requires_grad());
  ctx->saved_data["dz"] = r.dz;
  ctx->saved_data["dB"] = r.dB;
  return r.sse;
}

torch::autograd::variable_list ReProjectionLossFunction::backward(torch::autograd::AutogradContext* ctx,
                                                                  torch::autograd::variable_list grad_outputs) {
  const auto& g = grad_outputs[0];
  auto scaled = [&](const char* name, int64_t input) -> torch::Tensor {
    if (!ctx->needs_input_grad(input)) return {};
    const auto& saved = ctx->saved_data[name];
    if (!saved.isTensor() || !saved.toTensor().defined()) return {};
    return saved.toTensor() * g;
  };
  // One slot per forward argument: z, B, then the constants model, obs and counted.
  return {scaled("dz", 0), scaled("dB", 1), torch::Tensor(), torch::Tensor(), torch::Tensor()};
}

SquaredError reprojection_squared_error(const torch::Tensor& z, const TabulatedSvbrdf& model,
                                        const PreparedObservations& obs, const torch::Tensor& scored) {
  auto counted = obs.mask;
  if (scored.defined()) {
    check_shape(scored, "scored", {obs.n_p(), obs.m()}, "bool [n_p, m] like the observations");
    TORCH_CHECK(scored.scalar_type() == torch::kBool, "scored must be bool, got ", scored.scalar_type());
    counted = scored & obs.mask;
  }
  SquaredError e;
  e.sse = ReProjectionLossFunction::apply(z, model.basis(), model, obs, counted);
  e.n_values = counted.sum().item<int64_t>() * obs.channels();
  return e;
}

}  // namespace den
