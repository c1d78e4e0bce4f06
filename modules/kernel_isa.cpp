// Which clone of the layers' kernels runs (modules/kernel_isa.h, modules/detail/kernel_isa.h).
#include <den/modules/detail/kernel_isa.h>

#include <c10/util/Exception.h>

#include <atomic>
#include <cstdlib>
#include <string>

namespace den {
namespace {
/// DEN_KERNEL_ISA if set, else the CPU's best.
KernelIsa first_choice() {
  const char* env = std::getenv("DEN_KERNEL_ISA");
  if (env == nullptr || *env == '\0') return cpu_has_avx2_fma() ? KernelIsa::Avx2Fma : KernelIsa::Baseline;
  const std::string v = env;
  TORCH_CHECK(v == "baseline" || v == "avx2", "DEN_KERNEL_ISA is '", v, "'; expected baseline or avx2");
  TORCH_CHECK(v == "baseline" || cpu_has_avx2_fma(), "DEN_KERNEL_ISA is avx2, but this CPU has no AVX2 + FMA",
              " (or den was built without the clone)");
  return v == "avx2" ? KernelIsa::Avx2Fma : KernelIsa::Baseline;
}

KernelIsa initial_isa() {
  static const KernelIsa isa = first_choice();
  return isa;
}

std::atomic<KernelIsa>& chosen_isa() {
  static std::atomic<KernelIsa> isa{initial_isa()};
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

const char* kernel_isa_name(KernelIsa isa) { return isa == KernelIsa::Avx2Fma ? "avx2" : "baseline"; }

void set_kernel_isa(KernelIsa isa) {
  TORCH_CHECK(isa != KernelIsa::Avx2Fma || cpu_has_avx2_fma(),
              "set_kernel_isa: this CPU has no AVX2 + FMA (or den was built without the clone)");
  chosen_isa().store(isa, std::memory_order_relaxed);
}

void reset_kernel_isa() { chosen_isa().store(initial_isa(), std::memory_order_relaxed); }

}  // namespace den
