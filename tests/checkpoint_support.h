#pragma once
// Helpers of the resume and crash-safety tests: a finished run's model tensors from its checkpoint, a file's
// bytes, and bit-for-bit comparison of tensor lists.
#include <gtest/gtest.h>

#include <den/train/checkpoint.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

namespace den::test {

/// The parameters and buffers of the DEN (3 bases, RGB) in `out`/checkpoint.pt.
inline std::vector<torch::Tensor> checkpoint_tensors(const std::filesystem::path& out) {
  auto model = den::Den(den::TabulatedSvbrdf::neutral(3, 3));
  den::load_model_state((out / "checkpoint.pt").string(), model);
  std::vector<torch::Tensor> t;
  for (const auto& p : model->named_parameters()) t.push_back(p.value().clone());
  for (const auto& b : model->named_buffers()) t.push_back(b.value().clone());
  return t;
}

inline std::string file_bytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

inline void expect_identical(const std::vector<torch::Tensor>& a, const std::vector<torch::Tensor>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t k = 0; k < a.size(); ++k) EXPECT_TRUE(torch::equal(a[k], b[k])) << "tensor " << k << " differs";
}

}  // namespace den::test
