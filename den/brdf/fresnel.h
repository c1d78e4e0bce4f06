#pragma once
// Schlick's approximation of the Fresnel reflectance (docs/design.md 3, the paper's Eq. 6):
//   F(i.h) = F0 + (1 - F0) w,   w = (1 - i.h)^5 the Schlick weight,
// F0 the reflectance at normal incidence. The one home of both formulas: the tensor code (den's observation terms,
// the Cook-Torrance model of the DSC baseline, den synth's GGX materials) and the scalar kernels (the basis
// evaluation, the initialisation's specular samples) call these, so every path rounds the same way.
//
// The weight is evaluated as products, ((1 - c)^2)^2 (1 - c): the same three roundings for a float, a double and
// a tensor element, where pow's rounding differs between std::pow and ATen's vectorised pow.
#include <torch/torch.h>

#include <type_traits>

// Forced inline: the scalar kernels are compiled once per instruction set (modules/detail/kernel_isa.h), and an
// out-of-line copy would round F in the baseline instruction set inside the AVX2 + FMA path.
#if defined(__GNUC__) || defined(__clang__)
#define DEN_FRESNEL_INLINE inline __attribute__((always_inline))
#else
#define DEN_FRESNEL_INLINE inline
#endif

namespace den {

/// The Schlick weight (1 - c)^5 of c = i.h. c must lie in [0, 1] (a cosine between directions of one
/// hemisphere): the callers clamp where their cosines can leave it, so that w stays in [0, 1].
template <typename T, typename = std::enable_if_t<std::is_floating_point<T>::value>>
DEN_FRESNEL_INLINE T schlick_weight(T c) {
  const T x = T(1) - c;
  const T x2 = x * x;
  return x2 * x2 * x;
}

/// The Schlick weight of every element of c (floating, values in [0, 1]), in c's dtype.
inline torch::Tensor schlick_weight(const torch::Tensor& c) {
  auto x = 1.0 - c;
  auto x2 = x * x;
  return x2 * x2 * x;
}

/// Schlick's F = F0 + (1 - F0) w from the weight w = schlick_weight(i.h), in T (float or double).
template <typename T, typename = std::enable_if_t<std::is_floating_point<T>::value>>
DEN_FRESNEL_INLINE T schlick_fresnel(T f0, T w) {
  return f0 + (T(1) - f0) * w;
}

/// Schlick's F for tensors: f0 and w broadcast against each other.
inline torch::Tensor schlick_fresnel(const torch::Tensor& f0, const torch::Tensor& w) { return f0 + (1.0 - f0) * w; }

/// Schlick's F of one F0 over a tensor of weights.
inline torch::Tensor schlick_fresnel(double f0, const torch::Tensor& w) { return f0 + (1.0 - f0) * w; }

}  // namespace den

#undef DEN_FRESNEL_INLINE
