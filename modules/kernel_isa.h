#pragma once
// Which instruction set the layers' kernels run with. They are compiled twice: for the baseline x86-64 that
// Debian builds for (SSE2), and for AVX2 with FMA; the CPU's best is chosen once per process. The two agree to
// rounding (float32: a few 1e-7 relative), so a fit's last digits depend on the clone: DEN_KERNEL_ISA=baseline
// gives the same digits on every x86-64 machine. metrics.json records the clone (`kernel_isa`).
namespace den {

enum class KernelIsa { Baseline, Avx2Fma };

/// The clone in use: DEN_KERNEL_ISA ("baseline" or "avx2") if set, else AVX2 + FMA where the CPU has both.
KernelIsa kernel_isa();
/// "baseline" or "avx2".
const char* kernel_isa_name(KernelIsa isa);
/// Whether this CPU can run the AVX2 + FMA clone (false where den was built without it).
bool cpu_has_avx2_fma();
/// Run the kernels with `isa` from now on (tests compare the clones); AVX2 on a CPU without it is refused.
void set_kernel_isa(KernelIsa isa);
/// Back to the choice of the first call (DEN_KERNEL_ISA, else the CPU's best).
void reset_kernel_isa();

}  // namespace den
