#pragma once
// The fully connected encoder f_Theta (paper Sec. 4.1): 8 layers of {2, 4, 8, 16, 8, 4, 2, 1} x n_c nodes,
// tanh after each but the last, softmax at the end so that z >= 0 and sums to 1. Glorot-uniform weights.
#include <torch/torch.h>

#include <vector>

namespace den {

/// How the DM distances d are scaled before the first layer (the paper does not say; docs/design.md 4 reports that
/// log(d) or d normalised to sum 1 let the weights collapse, while a constant scale or log(d) centred per
/// point trained well).
enum class EncoderInput {
  LogCentered,  ///< log(d) minus its mean over the bases of the point (default)
  Scaled,       ///< d times input_scale
};

struct EncoderOptions {
  explicit EncoderOptions(int64_t n_c) : n_c_(n_c) {}
  TORCH_ARG(int64_t, n_c);
  TORCH_ARG(EncoderInput, input) = EncoderInput::LogCentered;
  TORCH_ARG(double, input_scale) = 1e3;
};

class EncoderImpl : public torch::nn::Cloneable<EncoderImpl> {
 public:
  explicit EncoderImpl(const EncoderOptions& options);
  void reset() override;
  /// z [n_p, n_c] from d [n_p, n_c].
  torch::Tensor forward(const torch::Tensor& d);
  /// The layers' parameters as encoder_layers takes them: {W_0, b_0, W_1, b_1, ...} (modules/encoder_function.h).
  std::vector<torch::Tensor> layer_params() const;

  EncoderOptions options;
  torch::nn::ModuleList layers;
};
TORCH_MODULE(Encoder);

}  // namespace den
