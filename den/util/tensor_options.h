#pragma once
// Tensor options den's float64 geometry and reference code builds its tensors with.
#include <torch/types.h>

namespace den {

/// float64 on the CPU: the dtype of geometry, lights and the reference renderers.
inline const torch::TensorOptions kF64 = torch::TensorOptions().dtype(torch::kFloat64);

}  // namespace den
