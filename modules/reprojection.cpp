#include <den/modules/reprojection.h>

#include <den/brdf/microfacet.h>
#include <den/util/checks.h>
#include <den/modules/reprojection_function.h>
#include <den/modules/reprojection_loss.h>

namespace den {

ReProjectionImpl::ReProjectionImpl(const ReProjectionOptions& options_) : options(options_) { reset(); }

void ReProjectionImpl::reset() {
  const auto& o = options;
  TORCH_CHECK(o.n_c() >= 1, "ReProjection: n_c must be >= 1, got ", o.n_c());
  TORCH_CHECK(o.channels() == 1 || o.channels() == 3, "ReProjection: channels must be 1 or 3, got ", o.channels());
  check_table_size(o.brdf().n_s(), "n_s");
  // A neutral start (flat grey diffuse, no specular); an initialisation replaces it through set_basis().
  auto init = torch::zeros({o.brdf().n_s() + 1, o.n_c(), o.channels()});
  init[o.brdf().n_s()].fill_(0.5);
  B = register_parameter("B", init);
  f0 = register_buffer("f0", torch::full({o.n_c()}, o.f0()));
  svbrdf_ = TabulatedSvbrdf(B, f0, o.brdf(), "B");
}

torch::Tensor ReProjectionImpl::forward(const torch::Tensor& z, const PreparedObservations& obs) {
  if (options.exact_shadowing()) {
    check_shape(z, "z", {obs.n_p(), options.n_c()}, "[n_p, n_c] matching the observations and B");
    return render(z, eval_bases(svbrdf_, obs.terms, ShadowMode::Exact), obs.radiance);
  }
  return reprojection(z, svbrdf_, obs);
}

SquaredError ReProjectionImpl::squared_error(const torch::Tensor& z, const PreparedObservations& obs,
                                             const torch::Tensor& scored) {
  if (options.exact_shadowing()) return den::squared_error(forward(z, obs), obs, scored);
  check_shape(z, "z", {obs.n_p(), options.n_c()}, "[n_p, n_c] matching the observations and B");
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
