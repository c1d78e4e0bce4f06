#include <den/util/checks.h>

#include <sstream>

namespace den {

void check_table_size(int64_t n, const char* name) {
  TORCH_CHECK(n >= 2, name, " must be >= 2 (a table needs two samples to interpolate), got ", n);
}

std::string shape_string(const torch::Tensor& t) {
  if (!t.defined()) return "undefined";
  std::ostringstream os;
  os << t.sizes();
  return os.str();
}

void check_finite(const torch::Tensor& t, const char* name) {
  TORCH_CHECK(t.defined(), name, " is undefined");
  TORCH_CHECK(t.scalar_type() == torch::kFloat32 || t.scalar_type() == torch::kFloat64, name,
              " must be float32 or float64, got ", t.scalar_type());
  TORCH_CHECK(torch::isfinite(t).all().item<bool>(), name, " ", shape_string(t),
              " holds NaN or Inf values; expected finite values");
}

void check_shape(const torch::Tensor& t, const char* name, const std::vector<int64_t>& expected,
                 const char* what) {
  TORCH_CHECK(t.defined(), name, " is undefined; expected shape ", what);
  bool ok = t.dim() == static_cast<int64_t>(expected.size());
  for (size_t d = 0; ok && d < expected.size(); ++d) ok = expected[d] < 0 || t.size(d) == expected[d];
  TORCH_CHECK(ok, name, " has shape ", shape_string(t), "; expected ", what);
}

void check_same_dtype(const torch::Tensor& a, const char* a_name, const torch::Tensor& b, const char* b_name) {
  TORCH_CHECK(a.scalar_type() == b.scalar_type(), a_name, " is ", a.scalar_type(), " but ", b_name, " is ",
              b.scalar_type(), "; expected the same dtype");
}

}  // namespace den
