#pragma once
// The layers' kernels compiled twice: for the baseline x86-64 the library is built for (SSE2), and for AVX2 with
// FMA, chosen once per process from the CPU (`cpuid`). A kernel body is a struct with a static `run(args, begin,
// end)` marked DEN_ALWAYS_INLINE, so each clone inlines its own copy, basis evaluation included. Debian builds
// for the baseline, so without this the kernels' loops over bases and colours run four lanes wide at most.
// Internal to den (modules/ and the optimiser step in train/).
#include <den/modules/kernel_isa.h>

#include <cstdint>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define DEN_ALWAYS_INLINE inline __attribute__((always_inline))
#define DEN_ALWAYS_INLINE_LAMBDA __attribute__((always_inline))
#define DEN_TARGET_AVX2 __attribute__((target("avx2,fma")))
#define DEN_KERNEL_CLONES 1
#else
#define DEN_ALWAYS_INLINE inline
#define DEN_ALWAYS_INLINE_LAMBDA
#define DEN_TARGET_AVX2
#define DEN_KERNEL_CLONES 0
#endif

namespace den {
namespace detail {

#if DEN_KERNEL_CLONES
template <typename Body, typename Args>
DEN_TARGET_AVX2 void run_kernel_avx2(const Args& args, int64_t begin, int64_t end) {
  Body::run(args, begin, end);
}
#endif

template <typename Body, typename Args>
void run_kernel_baseline(const Args& args, int64_t begin, int64_t end) {
  Body::run(args, begin, end);
}

/// Body::run(args, begin, end) in the clone for kernel_isa().
template <typename Body, typename Args>
void run_kernel(const Args& args, int64_t begin, int64_t end) {
#if DEN_KERNEL_CLONES
  if (kernel_isa() == KernelIsa::Avx2Fma) return run_kernel_avx2<Body>(args, begin, end);
#endif
  run_kernel_baseline<Body>(args, begin, end);
}

}  // namespace detail
}  // namespace den
