#include <den/util/allocator.h>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace den {

bool tune_allocator() {
#if defined(__GLIBC__)
  constexpr int kMmapThreshold = 32 * 1024 * 1024;  // glibc's largest allowed value on 64-bit
  constexpr int kTrimThreshold = 1024 * 1024 * 1024;  // keep up to 1 GB of freed heap mapped for reuse
  constexpr int kTopPad = 64 * 1024 * 1024;            // grow the heap in 64 MB steps
  return mallopt(M_MMAP_THRESHOLD, kMmapThreshold) == 1 && mallopt(M_TRIM_THRESHOLD, kTrimThreshold) == 1 &&
         mallopt(M_TOP_PAD, kTopPad) == 1;
#else
  return false;
#endif
}

}  // namespace den
