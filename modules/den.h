#pragma once
// The Deep Embedding Network (paper Sec. 4, Fig. 2): DM -> 8-layer encoder -> softmax -> RP.
#include <den/modules/distance_measure.h>
#include <den/modules/loss.h>
#include <den/modules/encoder.h>
#include <den/modules/reprojection.h>

namespace den {

struct DenOptions {
  DenOptions() = default;
  TORCH_ARG(EncoderInput, encoder_input) = EncoderInput::LogCentered;
  TORCH_ARG(double, encoder_input_scale) = 1e3;
  /// The measured variant where DM's B* is trained through DM's backward as well (default: a refreshed copy).
  TORCH_ARG(bool, trainable_dm) = false;
  /// RP's options (exact_shadowing: exact gradients through S by autograd instead of the Eq. 11 backward).
  TORCH_ARG(ReProjectionOptions, reprojection) = ReProjectionOptions();
};

struct DenOutput {
  torch::Tensor rendered;  ///< I^ [n_p, m, C]
  torch::Tensor z;         ///< blend weights [n_p, n_c]
  torch::Tensor d;         ///< DM distances [n_p, n_c]
};

class DenImpl : public torch::nn::Cloneable<DenImpl> {
 public:
  /// DM and RP over copies of `model`'s B* (n_c bases of C colours), with its F0 and options; the encoder for its
  /// n_c. E.g. TabulatedSvbrdf::neutral(n_c, channels, brdf, f0), then set_basis with an initialisation.
  explicit DenImpl(const TabulatedSvbrdf& model, const DenOptions& options = {});
  /// Rebuilds the layers from RP's model (what clone() needs; the encoder starts anew).
  void reset() override;

  DenOutput forward(const PreparedObservations& obs);
  /// z from `seen` (DM and encoder), the rendering of all of `obs` (RP): the same points, `seen` with some
  /// observations' DM weights zeroed (the trainer's light hold-out, TrainerOptions::light_holdout).
  DenOutput forward(const PreparedObservations& seen, const PreparedObservations& obs);
  /// The training step's error: z from `seen` as in forward(seen, obs), then squared_error(rendering of obs,
  /// obs, scored) with its gradients, fused (ReProjectionImpl::squared_error): the rendering is not formed.
  SquaredError squared_error(const PreparedObservations& seen, const PreparedObservations& obs,
                             const torch::Tensor& scored = {});
  /// Blend weights alone (no rendering), e.g. to export the weight map.
  torch::Tensor encode(const PreparedObservations& obs);

  /// Copy B* from RP into DM: the trainer calls it after every batch (weight sharing without double updates).
  void sync_dm();
  /// Set B* in both layers (initialisation).
  void set_basis(const torch::Tensor& B);
  /// D >= 0 and k_d >= 0 after an optimiser step; DM is re-synchronised.
  void project();
  /// The fitted model: RP's B* (the trained parameter, shared), F0 and the options.
  const TabulatedSvbrdf& svbrdf() const { return rp->svbrdf(); }
  int64_t n_c() const { return svbrdf().n_c(); }
  int64_t channels() const { return svbrdf().channels(); }

  DenOptions options;
  DistanceMeasure dm{nullptr};
  Encoder encoder{nullptr};
  ReProjection rp{nullptr};

 private:
  void build(const TabulatedSvbrdf& model);
};
TORCH_MODULE(Den);

}  // namespace den
