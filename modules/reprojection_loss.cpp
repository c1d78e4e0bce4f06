#include <den/modules/reprojection_loss.h>

#include <den/brdf/microfacet.h>
#include <den/modules/detail/kernels.h>
#include <den/util/checks.h>

namespace den {

namespace {
/// The fused pass, with the gradients asked for.
ReprojectionSse sse_pass(const torch::Tensor& z, const torch::Tensor& B, const TabulatedSvbrdf& model,
                         const PreparedObservations& obs, const torch::Tensor& counted, bool need_z, bool need_B) {
  model.check_terms(obs.terms, "reprojection loss");
  check_finite(B, "B");  // a NaN in B* would spread through every rendered pixel and gradient
  check_finite(z, "z");
  return reprojection_sse(z, B, model.f0(), obs.terms, model.shadow(), obs.radiance, obs.target, counted, need_z,
                          need_B);
}
}  // namespace

torch::Tensor ReProjectionLossFunction::forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& z,
                                                const torch::Tensor& B, const TabulatedSvbrdf& model,
                                                const PreparedObservations& obs, const torch::Tensor& counted) {
  auto r = sse_pass(z, B, model, obs, counted, z.requires_grad(), B.requires_grad());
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
  // Without grad mode (an evaluation) no gradient is formed, whatever the inputs' requires_grad says.
  e.sse = torch::GradMode::is_enabled()
              ? ReProjectionLossFunction::apply(z, model.basis(), model, obs, counted)
              : sse_pass(z, model.basis().detach(), model, obs, counted, false, false).sse;
  e.n_values = counted.sum().item<int64_t>() * obs.channels();
  return e;
}

}  // namespace den
