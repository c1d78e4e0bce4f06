// Which clone of the layers' kernels runs (modules/detail/kernel_isa.h).
#include <den/modules/detail/kernel_isa.h>

#include <c10/util/Exception.h>

#include <atomic>

namespace den {
namespace detail {
namespace {
KernelIsa best_kernel_isa() { return cpu_has_avx2_fma() ? KernelIsa::Avx2Fma : KernelIsa::Baseline; }

std::atomic<KernelIsa>& chosen_isa() {
  static std::atomic<KernelIsa> isa{best_kernel_isa()};
  return isa;
}
}  // namespace

bool cpu_has_avx2_fma() {
#if DEN_KERNEL_CLONES
  static const bool has = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return has;
#else
  return false;
#endif
}

KernelIsa kernel_isa() { return chosen_isa().load(std::memory_order_relaxed); }

void set_kernel_isa(KernelIsa isa) {
  TORCH_CHECK(isa != KernelIsa::Avx2Fma || cpu_has_avx2_fma(),
              "set_kernel_isa: this CPU has no AVX2 + FMA (or den was built without the clone)");
  chosen_isa().store(isa, std::memory_order_relaxed);
}

void reset_kernel_isa() { chosen_isa().store(best_kernel_isa(), std::memory_order_relaxed); }

}  // namespace detail
}  // namespace den
