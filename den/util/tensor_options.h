#pragma once
// Tensor options den's float64 geometry and reference code builds its tensors with.
#include <torch/types.h>

#include <vector>

namespace den {

/// float64 on the CPU: the dtype of geometry, lights and the reference renderers.
inline const torch::TensorOptions kF64 = torch::TensorOptions().dtype(torch::kFloat64);

/// The values of `t` (any shape, any real dtype), flattened, as doubles.
inline std::vector<double> to_vector(const torch::Tensor& t) {
  auto c = t.to(torch::kFloat64).contiguous();
  return std::vector<double>(c.data_ptr<double>(), c.data_ptr<double>() + c.numel());
}

}  // namespace den
