#pragma once
// Rows of several tensors at the same indices, in one pass: a training batch's gather (PreparedObservations::
// select).
//
// A batch of 1024 points reads the rows of up to 13 tensors ([n_p, m] and [n_p, m, C]; on pot1's training layout
// 9 of them, 65 bytes per observation). One index_select per tensor is a parallel region per tensor, each with
// its own TensorIterator set-up and its own walk over the indices; here one parallel loop over the rows copies
// every tensor's row of each index in turn, so each index is read once and the copies of a row stay on one
// thread. The values are copied bit for bit: the result equals index_select's.
#include <torch/torch.h>

#include <vector>

namespace den {

/// out[t] = sources[t].index_select(0, rows) for every t. `rows`: int64 (or int32) [k], each in [0, n) where
/// n = sources[t].size(0) for every defined source (all must agree). An undefined source gives an undefined
/// result. Contiguous sources are copied row by row in one at::parallel_for over the rows; others go through
/// index_select. Each output is a new contiguous tensor [k, ...] of its source's dtype.
std::vector<torch::Tensor> gather_rows(const std::vector<torch::Tensor>& sources, const torch::Tensor& rows);

}  // namespace den
