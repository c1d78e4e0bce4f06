#pragma once
// Argument checks shared by the tensor functions: every message names the argument and what was expected.
#include <torch/torch.h>

#include <string>
#include <vector>

namespace den {

/// A table needs at least two samples to interpolate (n_s >= 2, n_t >= 2).
void check_table_size(int64_t n, const char* name);

/// `t` is defined, floating (float32 or float64) and free of NaN and Inf.
void check_finite(const torch::Tensor& t, const char* name);

/// `t` has t.dim() == expected.size() and each size equal to expected[d] where expected[d] >= 0
/// (-1 leaves that size free). `what` names the layout in the message, e.g. "[n_p, m, 3]".
void check_shape(const torch::Tensor& t, const char* name, const std::vector<int64_t>& expected,
                 const char* what);

/// Both tensors have the same floating dtype.
void check_same_dtype(const torch::Tensor& a, const char* a_name, const torch::Tensor& b, const char* b_name);

/// "[2, 3, 4]" for messages.
std::string shape_string(const torch::Tensor& t);

}  // namespace den
