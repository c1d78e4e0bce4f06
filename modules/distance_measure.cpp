#include <den/modules/distance_measure.h>

#include <den/util/checks.h>
#include <den/modules/distance_measure_function.h>

namespace den {

DistanceMeasureImpl::DistanceMeasureImpl(const TabulatedSvbrdf& model) : svbrdf_(model) {
  TORCH_CHECK(model.defined(), "DistanceMeasure: the model is undefined; expected e.g. TabulatedSvbrdf::neutral");
  reset();
}

void DistanceMeasureImpl::reset() {
  B = register_buffer("B", svbrdf_.basis().detach().clone());
  f0 = register_buffer("f0", svbrdf_.f0().detach().clone());
  svbrdf_ = TabulatedSvbrdf(B, f0, svbrdf_.options(), "B", svbrdf_.given_f0());
}

torch::Tensor DistanceMeasureImpl::forward(const PreparedObservations& obs) {
  return distance_measure_layer(svbrdf_, obs);
}

torch::Tensor DistanceMeasureImpl::forward(const PreparedObservations& obs, const torch::Tensor& basis) {
  return distance_measure_layer(basis, svbrdf_, obs);
}

void DistanceMeasureImpl::copy_from(const torch::Tensor& value) {
  check_shape(value, "B", {B.size(0), B.size(1), B.size(2)}, "[n_s + 1, n_c, C] of this layer");
  torch::NoGradGuard no_grad;
  B.copy_(value);
}

}  // namespace den
