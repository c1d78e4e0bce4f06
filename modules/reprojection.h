#pragma once
// The Re-Projection layer (paper Sec. 4.2): the single-layer decoder that renders I^ from blend weights z and the
// tabulated basis BRDFs B*, its trainable weight.
#include <den/data/observations.h>
#include <den/model/tabulated_svbrdf.h>
#include <den/modules/loss.h>

#include <torch/torch.h>

namespace den {

struct ReProjectionOptions {
  ReProjectionOptions(int64_t n_c, int64_t channels = 3) : n_c_(n_c), channels_(channels) {}
  TORCH_ARG(int64_t, n_c);
  TORCH_ARG(int64_t, channels);
  /// Which terms the scene needs (n_s, n_t, shadowing, Fresnel, co-located): the options of the layer's model.
  TORCH_ARG(BrdfOptions, brdf) = BrdfOptions();
  /// Schlick F0 of every basis (fixed, not trained).
  TORCH_ARG(double, f0) = 0.04;
  /// false: the explicit Eq. 11 backward with S fixed within a step (fast, the paper's);
  /// true: autograd through the reference forward including S (exact gradient, slower, more memory).
  TORCH_ARG(bool, exact_shadowing) = false;
};

class ReProjectionImpl : public torch::nn::Cloneable<ReProjectionImpl> {
 public:
  explicit ReProjectionImpl(const ReProjectionOptions& options);
  void reset() override;

  /// I^ [n_p, m, C] from z [n_p, n_c] for the observations `obs` (their n_p must match z's).
  torch::Tensor forward(const torch::Tensor& z, const PreparedObservations& obs);

  /// squared_error(forward(z, obs), obs, scored) with its gradients, without forming I^ (the fused
  /// reprojection_squared_error; with exact_shadowing, rendered and scored as written).
  SquaredError squared_error(const torch::Tensor& z, const PreparedObservations& obs,
                             const torch::Tensor& scored = {});

  /// Replace B* [n_s + 1, n_c, C] (e.g. by an initialisation); keeps the parameter's dtype.
  void set_basis(const torch::Tensor& B);
  /// Project onto the constraints after an optimiser step: D >= 0 and k_d >= 0 (DESIGN.md 3).
  void project();
  /// The layer's model: B* (this layer's parameter, shared), F0 and the options.
  const TabulatedSvbrdf& svbrdf() const { return svbrdf_; }

  ReProjectionOptions options;
  torch::Tensor B;   ///< parameter [n_s + 1, n_c, C]: rows 0..n_s-1 the NDF tables, row n_s k_d
  torch::Tensor f0;  ///< buffer [n_c]

 private:
  TabulatedSvbrdf svbrdf_;
};
TORCH_MODULE(ReProjection);

}  // namespace den
