#include <den/modules/encoder.h>

#include <den/modules/encoder_function.h>

#include <den/util/checks.h>

namespace den {

EncoderImpl::EncoderImpl(const EncoderOptions& options_) : options(options_) { reset(); }

void EncoderImpl::reset() {
  const int64_t n_c = options.n_c();
  TORCH_CHECK(n_c >= 1, "Encoder: n_c must be >= 1, got ", n_c);
  static constexpr int64_t kWidths[] = {2, 4, 8, 16, 8, 4, 2, 1};
  layers = register_module("layers", torch::nn::ModuleList());
  int64_t in = n_c;
  for (int64_t w : kWidths) {
    torch::nn::Linear fc(in, w * n_c);
    torch::nn::init::xavier_uniform_(fc->weight);
    torch::nn::init::zeros_(fc->bias);
    layers->push_back(fc);
    in = w * n_c;
  }
}

torch::Tensor EncoderImpl::forward(const torch::Tensor& d) {
  check_shape(d, "d", {-1, options.n_c()}, "[n_p, n_c]");
  torch::Tensor x;
  if (options.input() == EncoderInput::LogCentered) {
    // d = 0 (a perfect match, or a point without valid observations) would give log 0: floor it far below any
    // distance met in practice.
    auto l = torch::log(d.clamp_min(1e-30));
    x = l - l.mean(1, true);
  } else {
    x = d * options.input_scale();
  }
  // The layers as one Function, their rows in blocks on the intra-op threads (modules/encoder_function.h).
  x = encoder_layers(x, layer_params());
  return torch::softmax(x, 1);
}

std::vector<torch::Tensor> EncoderImpl::layer_params() const {
  std::vector<torch::Tensor> params;
  for (const auto& layer : *layers) {
    const auto* fc = layer->as<torch::nn::Linear>();
    params.push_back(fc->weight);
    params.push_back(fc->bias);
  }
  return params;
}

}  // namespace den
