#include <den/util/blas.h>

#include <dlfcn.h>

namespace den {

bool limit_blas_threads(int threads) {
  using SetThreads = void (*)(int);
  // RTLD_DEFAULT: whichever loaded library provides it (libopenblas.so.0 under libblas.so.3).
  auto set = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
  if (set == nullptr) return false;
  set(threads < 1 ? 1 : threads);
  return true;
}

const char* blas_core() {
  using CoreName = char* (*)();
  auto name = reinterpret_cast<CoreName>(dlsym(RTLD_DEFAULT, "openblas_get_corename"));
  const char* core = name ? name() : nullptr;
  return core && *core ? core : "none";
}

}  // namespace den
