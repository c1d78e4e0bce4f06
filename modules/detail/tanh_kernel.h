#pragma once
// tanh over float32 in place: the encoder's activations (modules/encoder_function.cpp). Internal to modules/.
//
// ATen's tanh_ (Sleef's 1-ulp tanhf, through a TensorIterator per call) costs an epoch about as much as the
// encoder's GEMMs at their bound (an epoch on a DiLiGenT object evaluates tens of millions of activations; den
// bench epoch measures it). This one is the classic split of Cephes's tanhf, in one loop the compiler
// vectorises, in the kernels' clones (modules/detail/kernel_isa.h):
//   |x| < 0.625:  x + x^3 P(x^2), P of degree 4 (Cephes's minimax coefficients);
//   |x| >= 0.625: 1 - 2 / (e^{2|x|} + 1), e^{2|x|} = 2^k 2^f with k = round(2|x| log2 e), |f| <= 1/2 and 2^f by
//                 its Taylor series of degree 7 (truncation 5e-9 relative); |x| is clamped at 10, where tanh is
//                 already 1 in float32 (from 9.01 on 1 - tanh x is below half an ulp under 1), so 2^k stays a
//                 normal float;
//   the sign of x is copied onto the result (tanh is odd; -0 stays -0).
// Within 1 ulp of the correctly rounded tanh over every float32 tested in the AVX2 + FMA clone, and 2 in the
// baseline one, whose polynomials round at every step (TanhKernel tests: a sweep of [-12, 12]); ATen's Sleef tanhf
// is within 1. tanh(+-inf) = +-1, NaN stays NaN.
#include <cstdint>

namespace den {
namespace detail {

/// x[i] <- tanh(x[i]) for i < n.
void tanh_in_place(float* x, int64_t n);

/// x[r, c] <- tanh(x[r, c] + b[c]) for x [rows, cols] (row-major) and b [cols]: a layer's bias and activation in
/// one pass over its GEMM's output. The sum is rounded to float before the tanh, as addmm rounds its output.
void bias_tanh_in_place(float* x, const float* b, int64_t rows, int64_t cols);

/// The backward through tanh, in place: g[i] <- g[i] (1 - a[i] a[i]) for i < n, where a = tanh(x) is the
/// forward's output. Each product and difference is rounded as ATen's `g.mul_(1 - a * a)` rounds it (its own
/// translation unit, compiled without contracting them into FMAs), so the values are those to the bit, from one
/// pass instead of three and no temporaries.
void tanh_backward_in_place(float* g, const float* a, int64_t n);

}  // namespace detail
}  // namespace den
