#pragma once
// Numeric arrays in MATLAB MAT-files (Debian's matio, libmatio-dev): v5 (optionally zlib-compressed) and v7.3
// (HDF5) files are read; v5 is written.
//
// Orientation: MATLAB stores arrays column-major. The tensors here are indexed like the MATLAB array, so a
// MATLAB A of size H x W x 3 reads as t [H, W, 3] with t[r][c][k] = A(r+1, c+1, k+1): a MATLAB image (rows
// down, columns right) is an image tensor [H, W, C] as every other loader gives.
#include <torch/torch.h>

#include <string>
#include <utility>
#include <vector>

namespace den {

/// Read the real numeric (double, single or integer) array `name` from a MAT-file as float64 with MATLAB's
/// dimensions (a MATLAB 2-D array stays 2-D). Throws c10::Error naming the path (and the variable) for a missing
/// or truncated file, a non-MAT file, an absent variable (the message lists those present), or a variable that
/// is not a real numeric array (struct, cell, sparse, complex, char, logical).
torch::Tensor read_mat_array(const std::string& path, const std::string& name);

/// Names of the variables in a MAT-file, in file order.
std::vector<std::string> mat_variable_names(const std::string& path);

/// Write each (name, tensor) as a MATLAB double array (any real dtype, converted to float64; MATLAB's
/// dimensions = the tensor's, a 0-d or 1-d tensor becomes 1 x n) into a v5 MAT-file, zlib-compressed if
/// `compress`. Written to path + ".tmp" and renamed into place. Throws c10::Error naming the path on bad input
/// or an I/O failure.
void write_mat_arrays(const std::string& path, const std::vector<std::pair<std::string, torch::Tensor>>& arrays,
                      bool compress = true);

}  // namespace den
