#include <den/modules/loss.h>

#include <den/util/checks.h>

#include <cmath>
#include <limits>

namespace den {

SquaredError squared_error(const torch::Tensor& rendered, const PreparedObservations& obs,
                           const torch::Tensor& scored) {
  check_shape(rendered, "rendered", {obs.n_p(), obs.m(), obs.channels()}, "[n_p, m, C] like the observations");
  SquaredError e;
  if (!scored.defined()) {
    // Masked entries are 0 in both target and rendering, so they add nothing to the sum.
    e.sse = (rendered - obs.target).pow(2).sum();
    e.n_values = obs.n_values();
    return e;
  }
  check_shape(scored, "scored", {obs.n_p(), obs.m()}, "bool [n_p, m] like the observations");
  TORCH_CHECK(scored.scalar_type() == torch::kBool, "scored must be bool, got ", scored.scalar_type());
  auto counted = scored & obs.mask;
  e.sse = ((rendered - obs.target) * counted.unsqueeze(-1).to(rendered.scalar_type())).pow(2).sum();
  e.n_values = counted.sum().item<int64_t>() * obs.channels();
  return e;
}

torch::Tensor SquaredError::mse() const { return sse / static_cast<double>(std::max<int64_t>(1, n_values)); }

torch::Tensor reconstruction_loss(const torch::Tensor& rendered, const PreparedObservations& obs,
                                  const torch::Tensor& scored) {
  return squared_error(rendered, obs, scored).mse();
}

double psnr_from_mse(double mse) {
  return mse > 0 ? -10.0 * std::log10(mse) : std::numeric_limits<double>::infinity();
}

}  // namespace den
