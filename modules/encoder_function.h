#pragma once
// The encoder's layers (modules/encoder.h) as one torch::autograd::Function with an explicit backward, its rows
// split into blocks that run side by side on the intra-op threads.
//
//   a_0 = x,   a_{k+1} = tanh(a_k W_k^T + b_k)  (k = 0 .. L-2),   y = a_{L-1} W_{L-1}^T + b_{L-1}
//
// and back, for g = dLoss/dy and k = L-1 .. 0:
//
//   dW_k = g^T a_k,   db_k = sum over rows of g,   g <- (g W_k) * (1 - a_k^2)   (the last factor for k > 0: a_k
//   is then a tanh output; for k = 0 g W_0 is dx).
//
// Why: the GEMMs of 8 layers of at most 16 n_c nodes on a batch of 1024 rows are too small for a multi-threaded
// BLAS to gain from, and den runs OpenBLAS on one thread (den/util/blas.h), so under autograd the encoder would
// run on one core while the others wait. Each row's forward is its own and each weight gradient a sum over rows,
// so the rows split into blocks: each block's forward, and its share of every gradient, on a thread of its own,
// which spreads a forward and backward over the cores (den bench epoch measures it). The blocks depend on the
// row count alone (encoder_blocks) and the blocks' weight gradients are added in block order, so the result is
// the same at any thread count, bit for bit.
//
// Shapes: x [n, n_0]; params = {W_0, b_0, W_1, b_1, ...}, W_k [n_{k+1}, n_k], b_k [n_{k+1}]; all one floating dtype
// on the CPU. Returns y [n, n_L]. Gradients: one per tensor of (x, params), each skipped when not needed.
#include <torch/torch.h>

#include <vector>

namespace den {

/// The row blocks of an n-row input: one below 128 rows, else max(2, ceil(n / 512)) of equal size but the last.
/// Returns the block length (the last block may be shorter).
int64_t encoder_block_rows(int64_t n);

class EncoderLayersFunction : public torch::autograd::Function<EncoderLayersFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& x,
                               torch::TensorList params);
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grad_outputs);
};

/// y of the layers above: through EncoderLayersFunction when a gradient is wanted, else the same forward without
/// keeping the activations.
torch::Tensor encoder_layers(const torch::Tensor& x, const std::vector<torch::Tensor>& params);

}  // namespace den
