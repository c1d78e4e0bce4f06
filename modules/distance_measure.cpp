#include <den/modules/distance_measure.h>

#include <den/util/checks.h>
#include <den/modules/distance_measure_function.h>

namespace den {

DistanceMeasureImpl::DistanceMeasureImpl(const DistanceMeasureOptions& options_) : options(options_) { reset(); }

void DistanceMeasureImpl::reset() {
  const auto& o = options;
  TORCH_CHECK(o.n_c() >= 1, "DistanceMeasure: n_c must be >= 1, got ", o.n_c());
  TORCH_CHECK(o.channels() == 1 || o.channels() == 3, "DistanceMeasure: channels must be 1 or 3, got ",
              o.channels());
  check_table_size(o.brdf().n_s(), "n_s");
  auto init = torch::zeros({o.brdf().n_s() + 1, o.n_c(), o.channels()});
  init[o.brdf().n_s()].fill_(0.5);
  B = register_buffer("B", init);
  f0 = register_buffer("f0", torch::full({o.n_c()}, o.f0()));
  svbrdf_ = TabulatedSvbrdf(B, f0, o.brdf(), "B");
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
