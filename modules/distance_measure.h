#pragma once
// The Distance-Measure layer (paper Sec. 4.1, Eq. 9): the weighted distance from each point's observed
// reflectance to every basis BRDF, the encoder's input. Its B* is a buffer: a copy of RP's that the trainer
// refreshes after every batch (not trained).
#include <den/data/observations.h>
#include <den/model/tabulated_svbrdf.h>

#include <torch/torch.h>

namespace den {

class DistanceMeasureImpl : public torch::nn::Cloneable<DistanceMeasureImpl> {
 public:
  /// The layer over a copy of `model`'s B* (its buffer, in the model's dtype), with the model's F0 and options.
  explicit DistanceMeasureImpl(const TabulatedSvbrdf& model);
  /// Rebuilds the buffers from the layer's model (what clone() needs).
  void reset() override;

  /// d [n_p, n_c] for the observations `obs`.
  torch::Tensor forward(const PreparedObservations& obs);
  /// d with the gradient flowing into B (a table of this layer's shape; S held at this layer's copy): the
  /// trainable-DM variant passes RP's parameter, so DM's backward trains it too.
  torch::Tensor forward(const PreparedObservations& obs, const torch::Tensor& B);
  /// The layer's model over its copy of B*.
  const TabulatedSvbrdf& svbrdf() const { return svbrdf_; }
  /// Copy B* [n_s + 1, n_c, C] in (the weight sharing with RP, docs/design.md 4).
  void copy_from(const torch::Tensor& B);

  torch::Tensor B;   ///< buffer [n_s + 1, n_c, C]
  torch::Tensor f0;  ///< buffer [n_c]

 private:
  TabulatedSvbrdf svbrdf_;
};
TORCH_MODULE(DistanceMeasure);

}  // namespace den
