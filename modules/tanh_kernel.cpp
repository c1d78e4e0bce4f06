// The encoder's tanh over float32 (modules/detail/tanh_kernel.h). Compiled with -fno-trapping-math, its own
// translation unit (CMakeLists.txt): with FP traps assumed possible GCC does not if-convert the two branches'
// select, and the loop stays scalar (several times slower); no value changes, since den enables no FP traps.
#include <den/modules/detail/tanh_kernel.h>

#include <den/modules/detail/kernel_isa.h>

#include <algorithm>
#include <cmath>
#include <cstring>

namespace den {
namespace detail {
namespace {
/// tanh(v) by the split above.
DEN_ALWAYS_INLINE float tanh_value(float v) {
  const float a = std::fabs(v);
  // Small |x|: x + x^3 P(x^2) (Cephes tanhf).
  const float z = v * v;
  const float poly =
      (((-5.70498872745e-3f * z + 2.06390887954e-2f) * z - 5.37397155531e-2f) * z + 1.33314422036e-1f) * z -
      3.33332819422e-1f;
  const float p = std::fabs(poly * z * v + v);
  // Large |x|: 1 - 2 / (2^y + 1), y = 2|x| log2(e), with |x| <= 10 (above).
  const float y = std::min(a, 10.0f) * 2.88539008177792681472f;
  const float k = (y + 12582912.0f) - 12582912.0f;  // y rounded to the nearest integer (1.5 * 2^23 trick)
  const float t = (y - k) * 0.69314718055994530942f;  // f ln 2, |f| <= 1/2
  float e = 1.0f / 5040.0f;
  e = e * t + 1.0f / 720.0f;
  e = e * t + 1.0f / 120.0f;
  e = e * t + 1.0f / 24.0f;
  e = e * t + 1.0f / 6.0f;
  e = e * t + 0.5f;
  e = e * t + 1.0f;
  e = e * t + 1.0f;  // 2^f
  const int32_t bits = (static_cast<int32_t>(k) + 127) << 23;  // 2^k, 0 <= k <= 29
  float scale;
  std::memcpy(&scale, &bits, sizeof scale);
  const float q = 1.0f - 2.0f / (e * scale + 1.0f);
  return std::copysign(a < 0.625f ? p : q, v);
}

struct TanhBody {
  static DEN_ALWAYS_INLINE void run(float* const& data, int64_t begin, int64_t end) {
    float* __restrict x = data;
    for (int64_t i = begin; i < end; ++i) x[i] = tanh_value(x[i]);
  }
};

/// Rows [begin, end) of x [rows, cols] with the bias b [cols] added first (its own rounding, as addmm's).
struct BiasTanhArgs {
  float* x;
  const float* b;
  int64_t cols;
};
struct BiasTanhBody {
  static DEN_ALWAYS_INLINE void run(const BiasTanhArgs& a, int64_t begin, int64_t end) {
    const float* __restrict b = a.b;
    for (int64_t r = begin; r < end; ++r) {
      float* __restrict x = a.x + r * a.cols;
      for (int64_t c = 0; c < a.cols; ++c) x[c] = tanh_value(x[c] + b[c]);
    }
  }
};
}  // namespace

void tanh_in_place(float* x, int64_t n) {
  // The encoder calls this once per layer and block of rows, already on an intra-op thread of its own.
  run_kernel<TanhBody>(x, 0, n);
}

void bias_tanh_in_place(float* x, const float* b, int64_t rows, int64_t cols) {
  run_kernel<BiasTanhBody>(BiasTanhArgs{x, b, cols}, 0, rows);
}

}  // namespace detail
}  // namespace den
