// The Adam update's kernel (train/adam_kernel.h), in the kernels' clones (modules/detail/kernel_isa.h). No
// product here is left for the compiler to contract: each fused one is written as std::fma, the others end in a
// division.
#include <den/train/adam_kernel.h>

#include <den/modules/detail/kernel_isa.h>

#include <cmath>

namespace den {
namespace detail {
namespace {
template <typename scalar_t>
struct AdamBody {
  static DEN_ALWAYS_INLINE void run(const AdamJob<scalar_t>* const& jobs, int64_t begin, int64_t end) {
    for (int64_t k = begin; k < end; ++k) {
      const AdamJob<scalar_t>& j = jobs[k];
      scalar_t* __restrict p = j.p;
      const scalar_t* __restrict g = j.g;
      scalar_t* __restrict m = j.m;
      scalar_t* __restrict v = j.v;
      for (int64_t i = 0; i < j.n; ++i) {
        const scalar_t mi = std::fma(j.one_minus_beta1, g[i], m[i] * j.beta1);
        const scalar_t vi = std::fma(j.one_minus_beta2 * g[i], g[i], v[i] * j.beta2);
        const scalar_t d = std::sqrt(vi) / j.sqrt_bc2 + j.eps;
        p[i] = p[i] + (j.neg_step_size * mi) / d;
        m[i] = mi;
        v[i] = vi;
      }
    }
  }
};
}  // namespace

void adam_update(const AdamJob<float>* jobs, int64_t count) { run_kernel<AdamBody<float>>(jobs, 0, count); }
void adam_update(const AdamJob<double>* jobs, int64_t count) { run_kernel<AdamBody<double>>(jobs, 0, count); }

}  // namespace detail
}  // namespace den
