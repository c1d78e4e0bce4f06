#include <den/modules/reprojection.h>

#include <den/brdf/microfacet.h>
#include <den/util/checks.h>
#include <den/modules/reprojection_function.h>
#include <den/modules/reprojection_loss.h>

namespace den {

ReProjectionImpl::ReProjectionImpl(const TabulatedSvbrdf& model, const ReProjectionOptions& options_)
    : options(options_), svbrdf_(model) {
  TORCH_CHECK(model.defined(), "ReProjection: the model is undefined; expected e.g. TabulatedSvbrdf::neutral");
  reset();
}

void ReProjectionImpl::reset() {
  B = register_parameter("B", svbrdf_.basis().detach().clone());
  f0 = register_buffer("f0", svbrdf_.f0().detach().clone());
  svbrdf_ = TabulatedSvbrdf(B, f0, svbrdf_.options(), "B", svbrdf_.given_f0());
}

torch::Tensor ReProjectionImpl::forward(const torch::Tensor& z, const PreparedObservations& obs) {
  if (options.exact_shadowing()) {
    check_shape(z, "z", {obs.n_p(), svbrdf_.n_c()}, "[n_p, n_c] matching the observations and B");
    return render(z, eval_bases(svbrdf_, obs.terms, ShadowMode::Exact), obs.radiance);
  }
  return reprojection(z, svbrdf_, obs);
}

SquaredError ReProjectionImpl::squared_error(const torch::Tensor& z, const PreparedObservations& obs,
                                             const torch::Tensor& scored) {
  if (options.exact_shadowing()) return den::squared_error(forward(z, obs), obs, scored);
  check_shape(z, "z", {obs.n_p(), svbrdf_.n_c()}, "[n_p, n_c] matching the observations and B");
  return reprojection_squared_error(z, svbrdf_, obs, scored);
}

void ReProjectionImpl::set_basis(const torch::Tensor& value) {
  check_shape(value, "B", {B.size(0), B.size(1), B.size(2)}, "[n_s + 1, n_c, C] of this layer");
  check_finite(value, "B");
  torch::NoGradGuard no_grad;
  B.copy_(value);
}

void ReProjectionImpl::project() {
  torch::NoGradGuard no_grad;
  B.clamp_min_(0.0);
}

}  // namespace den
