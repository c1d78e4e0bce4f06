#pragma once
// The rendering error of Eq. 10 (docs/design.md 3), the one formula behind the training loss (with or without the
// light hold-out) and the logged and reported MSE and PSNR.
#include <den/data/observations.h>

namespace den {

/// Sum of (I^ - I)^2 over the valid observations of `obs` and their channels, and how many values it sums.
/// With `scored` (bool [n_p, m]) only the valid observations where it is true count: the light hold-out scores
/// the observations it hid from DM. rendered [n_p, m, C] is zero where obs is masked, as the layers render it.
struct SquaredError {
  torch::Tensor sse;     ///< 0-d, differentiable in `rendered`
  int64_t n_values = 0;  ///< observations counted times channels
  /// Eq. 10: sse / n_values (0-d; an empty set gives 0, not 0 / 0).
  torch::Tensor mse() const;
};
SquaredError squared_error(const torch::Tensor& rendered, const PreparedObservations& obs,
                           const torch::Tensor& scored = {});

/// The rendering loss (Eq. 10): squared_error(...).mse().
torch::Tensor reconstruction_loss(const torch::Tensor& rendered, const PreparedObservations& obs,
                                  const torch::Tensor& scored = {});

/// PSNR in dB for values in [0, 1]: -10 log10(mse); +inf for mse = 0.
double psnr_from_mse(double mse);

}  // namespace den
