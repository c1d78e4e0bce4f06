#pragma once
// What LibTorch 1.13's C++ API lacks: central finite differences and the error measure of a gradient check.
#include <torch/torch.h>

#include <functional>

namespace den {

/// d f / d x by central differences, (f(x + eps e_k) - f(x - eps e_k)) / (2 eps) for every entry k of x, with
/// f a scalar function of x (evaluated with grad mode off; x is perturbed in place and restored).
torch::Tensor central_difference(const std::function<double()>& f, torch::Tensor& x, double eps);

/// Richardson extrapolation of two central differences, (4 g(eps / 2) - g(eps)) / 3: truncation error
/// O(eps^4) instead of O(eps^2), for functions with strong curvature.
torch::Tensor richardson_difference(const std::function<double()>& f, torch::Tensor& x, double eps);

/// Largest entry-wise relative error of `actual` against `expected`: max_k |a_k - e_k| / max(|e_k|, floor),
/// floor = 1e-3 max_k |e_k| (so entries that are zero or tiny next to the largest one are judged against the
/// gradient's scale, not against 0); 0 when both are all zero.
double max_relative_error(const torch::Tensor& actual, const torch::Tensor& expected);

}  // namespace den
