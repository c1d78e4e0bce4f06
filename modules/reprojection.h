#pragma once
// The Re-Projection layer (paper Sec. 4.2): the single-layer decoder that renders I^ from blend weights z and the
// tabulated basis BRDFs B*, its trainable weight.
#include <den/data/observations.h>
#include <den/model/tabulated_svbrdf.h>
#include <den/modules/loss.h>

#include <torch/torch.h>

namespace den {

struct ReProjectionOptions {
  ReProjectionOptions() = default;
  /// false: the explicit Eq. 11 backward with S fixed within a step (fast, the paper's);
  /// true: autograd through the reference forward including S (exact gradient, slower, more memory).
  TORCH_ARG(bool, exact_shadowing) = false;
};

class ReProjectionImpl : public torch::nn::Cloneable<ReProjectionImpl> {
 public:
  /// The layer over a copy of `model`'s B* (its parameter, in the model's dtype), with the model's F0 (a buffer)
  /// and options: which terms the scene needs (n_s, n_t, shadowing, Fresnel, co-located). E.g.
  /// TabulatedSvbrdf::neutral(n_c, channels, brdf, f0), then set_basis.
  explicit ReProjectionImpl(const TabulatedSvbrdf& model, const ReProjectionOptions& options = {});
  /// Rebuilds the parameter and buffer from the layer's model (what clone() needs).
  void reset() override;

  /// I^ [n_p, m, C] from z [n_p, n_c] for the observations `obs` (their n_p must match z's).
  torch::Tensor forward(const torch::Tensor& z, const PreparedObservations& obs);

  /// squared_error(forward(z, obs), obs, scored) with its gradients, without forming I^ (the fused
  /// reprojection_squared_error; with exact_shadowing, rendered and scored as written).
  SquaredError squared_error(const torch::Tensor& z, const PreparedObservations& obs,
                             const torch::Tensor& scored = {});

  /// Replace B* [n_s + 1, n_c, C] (e.g. by an initialisation); keeps the parameter's dtype.
  void set_basis(const torch::Tensor& B);
  /// Project onto the constraints after an optimiser step: D >= 0 and k_d >= 0 (docs/design.md 3).
  void project();
  /// The layer's model: B* (this layer's parameter, shared), F0 (its buffer) and the options.
  const TabulatedSvbrdf& svbrdf() const { return svbrdf_; }

  ReProjectionOptions options;
  torch::Tensor B;   ///< parameter [n_s + 1, n_c, C]: rows 0..n_s-1 the NDF tables, row n_s k_d
  torch::Tensor f0;  ///< buffer [n_c]

 private:
  TabulatedSvbrdf svbrdf_;
};
TORCH_MODULE(ReProjection);

}  // namespace den
