#include <den/modules/den.h>

namespace den {

DenImpl::DenImpl(const TabulatedSvbrdf& model, const DenOptions& options_) : options(options_) { build(model); }

void DenImpl::reset() { build(rp->svbrdf()); }

void DenImpl::build(const TabulatedSvbrdf& model) {
  TORCH_CHECK(model.defined(), "Den: the model is undefined; expected e.g. TabulatedSvbrdf::neutral");
  const auto& o = options;
  dm = register_module("dm", DistanceMeasure(model));
  encoder = register_module(
      "encoder", Encoder(EncoderOptions(model.n_c()).input(o.encoder_input()).input_scale(o.encoder_input_scale())));
  rp = register_module("rp", ReProjection(model, o.reprojection()));
  sync_dm();
}

torch::Tensor DenImpl::encode(const PreparedObservations& obs) { return encoder->forward(dm->forward(obs)); }

DenOutput DenImpl::forward(const PreparedObservations& obs) { return forward(obs, obs); }

DenOutput DenImpl::forward(const PreparedObservations& seen, const PreparedObservations& obs) {
  TORCH_CHECK(seen.n_p() == obs.n_p() && seen.m() == obs.m(), "Den forward: seen [", seen.n_p(), ", ", seen.m(),
              "] and obs [", obs.n_p(), ", ", obs.m(), "] must hold the same points and images");
  DenOutput out;
  // The trainable-DM variant reads RP's parameter, so DM's backward adds to its gradient.
  out.d = options.trainable_dm() ? dm->forward(seen, rp->B) : dm->forward(seen);
  out.z = encoder->forward(out.d);
  out.rendered = rp->forward(out.z, obs);
  return out;
}

SquaredError DenImpl::squared_error(const PreparedObservations& seen, const PreparedObservations& obs,
                                    const torch::Tensor& scored) {
  TORCH_CHECK(seen.n_p() == obs.n_p() && seen.m() == obs.m(), "Den squared_error: seen [", seen.n_p(), ", ",
              seen.m(), "] and obs [", obs.n_p(), ", ", obs.m(), "] must hold the same points and images");
  const auto d = options.trainable_dm() ? dm->forward(seen, rp->B) : dm->forward(seen);
  return rp->squared_error(encoder->forward(d), obs, scored);
}

void DenImpl::sync_dm() { dm->copy_from(rp->B.detach()); }

void DenImpl::set_basis(const torch::Tensor& B) {
  rp->set_basis(B);
  sync_dm();
}

void DenImpl::project() {
  rp->project();
  sync_dm();
}

}  // namespace den
