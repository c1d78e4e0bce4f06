#include <den/util/finite_difference.h>

namespace den {

torch::Tensor central_difference(const std::function<double()>& f, torch::Tensor& x, double eps) {
  torch::NoGradGuard no_grad;
  TORCH_CHECK(x.is_contiguous(), "central_difference: x must be contiguous");
  auto grad = torch::zeros(x.sizes(), x.options().dtype(torch::kFloat64));
  auto flat = x.view({-1});
  auto g = grad.view({-1});
  for (int64_t k = 0; k < flat.numel(); ++k) {
    const double x0 = flat[k].item<double>();
    flat[k] = x0 + eps;
    const double fp = f();
    flat[k] = x0 - eps;
    const double fm = f();
    flat[k] = x0;
    g[k] = (fp - fm) / (2.0 * eps);
  }
  return grad;
}

torch::Tensor richardson_difference(const std::function<double()>& f, torch::Tensor& x, double eps) {
  auto coarse = central_difference(f, x, eps);
  auto fine = central_difference(f, x, 0.5 * eps);
  return (4.0 * fine - coarse) / 3.0;
}

double max_relative_error(const torch::Tensor& actual, const torch::Tensor& expected) {
  TORCH_CHECK(actual.sizes() == expected.sizes(), "max_relative_error: shapes differ, ", actual.sizes(), " vs ",
              expected.sizes());
  auto a = actual.to(torch::kFloat64);
  auto e = expected.to(torch::kFloat64);
  const double scale = e.abs().max().item<double>();
  const double diff = (a - e).abs().max().item<double>();
  if (scale == 0.0) return diff == 0.0 ? 0.0 : std::numeric_limits<double>::infinity();
  auto denom = e.abs().clamp_min(1e-3 * scale);
  return ((a - e).abs() / denom).max().item<double>();
}

}  // namespace den
