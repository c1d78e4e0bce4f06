#pragma once
// A content hash of tensors, for fingerprints (what a resumed run must match) and observation files.
#include <torch/torch.h>

#include <string>
#include <vector>

namespace den {

/// A hash of the tensors' bytes, shapes and dtypes in order (FNV-1a, 64 bit, as 16 hex digits); an undefined
/// tensor counts as a marker of its own.
std::string hash_tensors(const std::vector<torch::Tensor>& tensors);

}  // namespace den
