#pragma once
// The Distance-Measure layer (paper Sec. 4.1, Eq. 9): the weighted distance from each point's observed
// reflectance to every basis BRDF, the encoder's input. Its B* is a buffer: a copy of RP's that the trainer
// refreshes after every batch (not trained).
#include <den/data/observations.h>
#include <den/model/tabulated_svbrdf.h>

#include <torch/torch.h>

namespace den {

struct DistanceMeasureOptions {
  DistanceMeasureOptions(int64_t n_c, int64_t channels = 3) : n_c_(n_c), channels_(channels) {}
  TORCH_ARG(int64_t, n_c);
  TORCH_ARG(int64_t, channels);
  TORCH_ARG(BrdfOptions, brdf) = BrdfOptions();
  TORCH_ARG(double, f0) = 0.04;
};

class DistanceMeasureImpl : public torch::nn::Cloneable<DistanceMeasureImpl> {
 public:
  explicit DistanceMeasureImpl(const DistanceMeasureOptions& options);
  void reset() override;

  /// d [n_p, n_c] for the observations `obs`.
  torch::Tensor forward(const PreparedObservations& obs);
  /// d with the gradient flowing into B (a table of this layer's shape; S held at this layer's copy): the
  /// trainable-DM variant passes RP's parameter, so DM's backward trains it too.
  torch::Tensor forward(const PreparedObservations& obs, const torch::Tensor& B);
  /// The layer's model over its copy of B*.
  const TabulatedSvbrdf& svbrdf() const { return svbrdf_; }
  /// Copy B* [n_s + 1, n_c, C] in (the weight sharing with RP, DESIGN.md 4).
  void copy_from(const torch::Tensor& B);

  DistanceMeasureOptions options;
  torch::Tensor B;   ///< buffer [n_s + 1, n_c, C]
  torch::Tensor f0;  ///< buffer [n_c]

 private:
  TabulatedSvbrdf svbrdf_;
};
TORCH_MODULE(DistanceMeasure);

}  // namespace den
