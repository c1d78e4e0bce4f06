#pragma once
// The per-element Adam update of den::adam_step (train/adam_step.h), as a plain kernel over raw arrays: its own
// translation unit, built with -fno-math-errno (CMakeLists.txt) so that its square roots vectorise. Internal to
// train/.
#include <cstdint>

namespace den {
namespace detail {

/// One tensor's update: its pointers, size and the step's constants, each rounded to scalar_t as ATen rounds a
/// Scalar argument.
template <typename scalar_t>
struct AdamJob {
  scalar_t* p;
  const scalar_t* g;
  scalar_t* m;
  scalar_t* v;
  int64_t n;
  scalar_t beta1, one_minus_beta1, beta2, one_minus_beta2, sqrt_bc2, eps, neg_step_size;
};

/// The update of LibTorch 1.13's Adam::step for jobs[0 .. count), per element, in the order of its operations:
///   exp_avg.mul_(beta1).add_(grad, 1 - beta1)           m = fma(1 - b1, g, m * b1)
///   exp_avg_sq.mul_(beta2).addcmul_(grad, grad, 1 - b2)  v = fma((1 - b2) * g, g, v * b2)
///   denom = (exp_avg_sq.sqrt() / sqrt(bc2)).add_(eps)    d = sqrt(v) / sqrt(bc2) + eps
///   p.addcdiv_(exp_avg, denom, -step_size)               p = p + (-step_size * m) / d
/// (ATen's vectorised add with alpha and addcmul fuse their multiply-add; addcdiv does not.)
void adam_update(const AdamJob<float>* jobs, int64_t count);
void adam_update(const AdamJob<double>* jobs, int64_t count);

}  // namespace detail
}  // namespace den
