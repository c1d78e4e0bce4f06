#pragma once
// The tensor-file container of Dupuy & Jakob 2018 (Mitsuba's TensorFile): the 12-byte magic "tensor_file\0",
// a uint8 major and minor version (1.0), a uint32 field count, then per field: uint16 name length, the name,
// uint16 rank, uint8 dtype, uint64 offset, uint64[rank] shape; data at the offsets, little-endian.
#include <torch/torch.h>

#include <map>
#include <string>

namespace den {

/// The fields of a tensor file, by name, each as a CPU tensor of its stored shape: float16/32/64 widened to
/// float64, integers to int64 (uint8 fields stay uint8, e.g. `description`, a string). Throws c10::Error naming
/// the file and, where one is at fault, the field: missing file, bad magic, version other than 1.0, truncated
/// header or data, offsets or sizes out of the file, unknown dtype.
std::map<std::string, torch::Tensor> read_tensor_file(const std::string& path);

}  // namespace den
