#include <den/modules/encoder_function.h>

#include <den/modules/detail/tanh_kernel.h>
#include <den/util/checks.h>

#include <string>

namespace den {
namespace {
/// The shapes: x [n, n_0], W_k [n_{k+1}, n_k], b_k [n_{k+1}], one floating dtype, on the CPU.
void check_layers(const torch::Tensor& x, const std::vector<torch::Tensor>& params) {
  TORCH_CHECK(!params.empty() && params.size() % 2 == 0, "encoder_layers: params must be {W_0, b_0, W_1, b_1, ...}, ",
              "got ", params.size(), " tensors");
  check_shape(x, "x", {-1, -1}, "[n, n_0]");
  TORCH_CHECK(x.is_floating_point() && x.device().is_cpu(), "encoder_layers: x must be a floating CPU tensor");
  int64_t in = x.size(1);
  for (size_t k = 0; k < params.size() / 2; ++k) {
    const auto& W = params[2 * k];
    const auto& b = params[2 * k + 1];
    const std::string w_name = "W_" + std::to_string(k), b_name = "b_" + std::to_string(k);
    check_shape(W, w_name.c_str(), {-1, in}, "[n_{k+1}, n_k] (n_k: the previous layer's width)");
    check_shape(b, b_name.c_str(), {W.size(0)}, "[n_{k+1}]");
    check_same_dtype(x, "x", W, w_name.c_str());
    check_same_dtype(x, "x", b, b_name.c_str());
    in = W.size(0);
  }
}

/// tanh in place: den's float32 kernel (modules/detail/tanh_kernel.h), ATen's for other dtypes.
void tanh_layer(torch::Tensor& out) {
  if (out.scalar_type() == torch::kFloat32 && out.is_contiguous())
    return detail::tanh_in_place(out.data_ptr<float>(), out.numel());
  out.tanh_();
}

/// Whether a hidden layer's output and bias take den's fused float32 bias and tanh.
bool fused_bias_tanh(const torch::Tensor& out, const torch::Tensor& b) {
  return out.scalar_type() == torch::kFloat32 && out.is_contiguous() && b.is_contiguous() && out.dim() == 2 &&
         b.numel() == out.size(1);
}

/// g <- g (1 - a^2): den's float32 kernel, the same values as ATen's `g.mul_(1 - a * a)`, which other dtypes
/// take. g is the block's own gradient (a fresh GEMM output); a may be a block of rows of a_k.
void tanh_backward_layer(torch::Tensor& g, const torch::Tensor& a) {
  if (g.scalar_type() == torch::kFloat32 && g.is_contiguous() && a.is_contiguous() && a.sizes() == g.sizes())
    return detail::tanh_backward_in_place(g.data_ptr<float>(), a.data_ptr<float>(), g.numel());
  g.mul_(1 - a * a);
}

/// Rows [begin, begin + rows) of every layer: acts[k] (k >= 1) receive the tanh outputs a_k, y the last layer's.
void forward_block(const torch::Tensor& x, const std::vector<torch::Tensor>& params, std::vector<torch::Tensor>& acts,
                   const torch::Tensor& y, int64_t begin, int64_t rows) {
  const size_t L = params.size() / 2;
  auto in = x.narrow(0, begin, rows);
  for (size_t k = 0; k < L; ++k) {
    auto out = (k + 1 < L ? acts[k + 1] : y).narrow(0, begin, rows);
    const auto& b = params[2 * k + 1];
    if (k + 1 < L && fused_bias_tanh(out, b)) {
      // The GEMM alone, then bias and tanh in one pass: the same values as addmm, which adds the bias C it was
      // handed to the product in one rounding, and saves addmm's pass that copies the bias into every row.
      torch::mm_out(out, in, params[2 * k].t());
      detail::bias_tanh_in_place(out.data_ptr<float>(), b.data_ptr<float>(), out.size(0), out.size(1));
    } else {
      torch::addmm_out(out, b, in, params[2 * k].t());
      if (k + 1 < L) tanh_layer(out);
    }
    in = out;
  }
}

/// The number of blocks of an n-row input (encoder_block_rows long, the last one shorter).
int64_t block_count(int64_t n) {
  const int64_t block = encoder_block_rows(n);
  return n == 0 ? 0 : (n + block - 1) / block;
}

/// Runs f(block, begin, rows) for every block of an n-row input, the blocks side by side on the intra-op threads.
template <typename F>
void for_each_block(int64_t n, const F& f) {
  const int64_t block = encoder_block_rows(n), blocks = block_count(n);
  at::parallel_for(0, blocks, 1, [&](int64_t b0, int64_t b1) {
    torch::NoGradGuard no_grad;  // (grad mode is the thread's own: a worker's is on, whatever the caller's)
    for (int64_t b = b0; b < b1; ++b) f(b, b * block, std::min(block, n - b * block));
  });
}

/// The layers' forward into fresh tensors: acts[k] [n, n_k] for k = 1 .. L-1 (acts[0] is x itself), and y.
torch::Tensor run_forward(const torch::Tensor& x, const std::vector<torch::Tensor>& params,
                          std::vector<torch::Tensor>& acts) {
  const size_t L = params.size() / 2;
  const int64_t n = x.size(0);
  const auto xc = x.contiguous();
  acts.assign(L, torch::Tensor());
  acts[0] = xc;
  for (size_t k = 1; k < L; ++k) acts[k] = torch::empty({n, params[2 * (k - 1)].size(0)}, x.options());
  auto y = torch::empty({n, params[2 * (L - 1)].size(0)}, x.options());
  for_each_block(n, [&](int64_t, int64_t begin, int64_t rows) { forward_block(xc, params, acts, y, begin, rows); });
  return y;
}
}  // namespace

int64_t encoder_block_rows(int64_t n) {
  if (n < 128) return std::max<int64_t>(1, n);
  const int64_t blocks = std::max<int64_t>(2, (n + 511) / 512);
  return (n + blocks - 1) / blocks;
}

torch::Tensor EncoderLayersFunction::forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& x,
                                             torch::TensorList param_list) {
  const std::vector<torch::Tensor> params(param_list.begin(), param_list.end());
  check_layers(x, params);
  std::vector<torch::Tensor> acts;
  auto y = run_forward(x, params, acts);
  std::vector<torch::Tensor> saved = acts;  // a_0 .. a_{L-1}, then the weights
  for (size_t k = 0; k < params.size(); k += 2) saved.push_back(params[k]);
  ctx->save_for_backward(saved);
  return y;
}

torch::autograd::variable_list EncoderLayersFunction::backward(torch::autograd::AutogradContext* ctx,
                                                               torch::autograd::variable_list grad_outputs) {
  const auto saved = ctx->get_saved_variables();
  const size_t L = saved.size() / 2;
  const auto g_out = grad_outputs[0].contiguous();
  const int64_t n = g_out.size(0);
  // One slot per tensor of the forward's arguments: x, then W_0, b_0, W_1, b_1, ...
  const bool need_x = ctx->needs_input_grad(0);
  std::vector<bool> need_W(L), need_b(L);
  size_t last_needed = 0;  // the first layer whose input gradient is still needed below it
  for (size_t k = 0; k < L; ++k) {
    need_W[k] = ctx->needs_input_grad(1 + 2 * k);
    need_b[k] = ctx->needs_input_grad(2 + 2 * k);
  }
  while (last_needed < L && !need_W[last_needed] && !need_b[last_needed]) ++last_needed;
  const size_t stop = need_x ? 0 : last_needed;  // g need not be carried below layer `stop`
  const int64_t blocks = block_count(n);
  // Per block, per layer: that block's share of dW_k and db_k.
  std::vector<std::vector<torch::Tensor>> dW(blocks, std::vector<torch::Tensor>(L)), db = dW;
  torch::Tensor dx = need_x ? torch::empty_like(saved[0]) : torch::Tensor();
  for_each_block(n, [&](int64_t b, int64_t begin, int64_t rows) {
    auto g = g_out.narrow(0, begin, rows);
    for (size_t k = L; k-- > stop;) {
      const auto a = saved[k].narrow(0, begin, rows);
      const auto& W = saved[L + k];
      if (need_W[k]) dW[b][k] = g.t().mm(a);
      if (need_b[k]) db[b][k] = g.sum(0);
      if (k == stop && !(k == 0 && need_x)) break;
      g = g.mm(W);
      if (k > 0) tanh_backward_layer(g, a);  // tanh' at the previous layer's output
    }
    if (need_x) dx.narrow(0, begin, rows).copy_(g);
  });
  torch::autograd::variable_list grads{dx};
  for (size_t k = 0; k < L; ++k) {
    torch::Tensor w, c;
    for (int64_t b = 0; b < blocks; ++b) {  // added in block order: the same at any thread count
      if (need_W[k]) w = b == 0 ? dW[b][k] : w + dW[b][k];
      if (need_b[k]) c = b == 0 ? db[b][k] : c + db[b][k];
    }
    const auto& W = saved[L + k];
    if (need_W[k] && blocks == 0) w = torch::zeros_like(W);
    if (need_b[k] && blocks == 0) c = torch::zeros({W.size(0)}, W.options());
    grads.push_back(w);
    grads.push_back(c);
  }
  return grads;
}

torch::Tensor encoder_layers(const torch::Tensor& x, const std::vector<torch::Tensor>& params) {
  bool wants_grad = x.requires_grad();
  for (const auto& p : params) wants_grad = wants_grad || p.requires_grad();
  // (a TensorList, not a vector: apply takes each of its tensors for an input that gradients flow to)
  if (torch::GradMode::is_enabled() && wants_grad) return EncoderLayersFunction::apply(x, torch::TensorList(params));
  check_layers(x, params);
  std::vector<torch::Tensor> acts;
  return run_forward(x, params, acts);
}

}  // namespace den
