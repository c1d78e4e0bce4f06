#include <den/util/random_mask.h>

#include <ATen/CPUGeneratorImpl.h>
#include <ATen/Parallel.h>

#include <cmath>
#include <mutex>

namespace den {
namespace {
constexpr uint64_t kGolden = 0x9E3779B97F4A7C15ull;  // SplitMix64's increment, 2^64 / phi

/// SplitMix64's output finaliser (Stafford's Mix13).
inline uint64_t mix64(uint64_t z) {
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
}  // namespace

torch::Tensor random_mask(int64_t rows, int64_t cols, double fraction, at::Generator& gen) {
  TORCH_CHECK(rows >= 0 && cols >= 0, "random_mask: rows and cols must be >= 0, got ", rows, " and ", cols);
  TORCH_CHECK(std::isfinite(fraction) && fraction >= 0.0 && fraction <= 1.0,
              "random_mask: fraction must be in [0, 1], got ", fraction);
  uint64_t seed = 0;
  {
    auto* g = at::check_generator<at::CPUGeneratorImpl>(gen);
    std::lock_guard<std::mutex> lock(gen.mutex());
    seed = g->random64();
  }
  auto out = torch::empty({rows, cols}, torch::kBool);
  if (fraction <= 0.0) return out.fill_(false);
  if (fraction >= 1.0) return out.fill_(true);
  // True where the entry's 64-bit number is below fraction * 2^64 (fraction < 1 here, so the product fits).
  const auto threshold = static_cast<uint64_t>(std::ldexp(fraction, 64));
  bool* p = out.data_ptr<bool>();
  at::parallel_for(0, rows * cols, 1 << 14, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i)
      p[i] = mix64(seed + static_cast<uint64_t>(i + 1) * kGolden) < threshold;
  });
  return out;
}

}  // namespace den
