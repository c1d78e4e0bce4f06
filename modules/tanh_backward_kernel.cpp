// The backward through the encoder's tanh over float32 (modules/detail/tanh_kernel.h). Compiled with
// -ffp-contract=off, its own translation unit (CMakeLists.txt): a * a, 1 - a a and g (1 - a a) are each rounded,
// as ATen's three operations round them, so that the gradients are ATen's to the bit.
#include <den/modules/detail/tanh_kernel.h>

#include <den/modules/detail/kernel_isa.h>

namespace den {
namespace detail {
namespace {
struct TanhBackwardArgs {
  float* g;
  const float* a;
};

struct TanhBackwardBody {
  static DEN_ALWAYS_INLINE void run(const TanhBackwardArgs& args, int64_t begin, int64_t end) {
    float* __restrict g = args.g;
    const float* __restrict a = args.a;
    for (int64_t i = begin; i < end; ++i) {
      const float square = a[i] * a[i];
      const float slope = 1.0f - square;
      g[i] = g[i] * slope;
    }
  }
};
}  // namespace

void tanh_backward_in_place(float* g, const float* a, int64_t n) {
  run_kernel<TanhBackwardBody>(TanhBackwardArgs{g, a}, 0, n);
}

}  // namespace detail
}  // namespace den
