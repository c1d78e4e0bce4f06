#pragma once
// Helpers shared by the RGL tests (tests/test_tensor_file.cpp, tests/test_rgl_material.cpp): where the data is,
// byte-level file I/O, a minimal tensor-file writer, random directions and error-message checks.
#include <gtest/gtest.h>

#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

namespace den::test {

inline constexpr double kPi = M_PI;
inline const std::vector<std::string> kMaterials = {"paper_white", "cc_ibiza_sunset", "satin_rosaline", "cg_sunflower"};

inline std::string shared_dir() {
#ifdef DEN_SHARED_DIR
  return DEN_SHARED_DIR;
#else
  return "../shared";
#endif
}
inline std::string rgl_dir() { return shared_dir() + "/data/rgl"; }
inline std::string rgl_file(const std::string& name) { return rgl_dir() + "/" + name + "_rgb.bsdf"; }

inline std::vector<uint8_t> read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<uint8_t>((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}
inline void write_bytes(const std::string& path, const std::vector<uint8_t>& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
}

// `fn` must throw c10::Error whose message holds every one of `parts`.
template <class Fn>
void expect_error(Fn&& fn, const std::vector<std::string>& parts) {
  try {
    fn();
    ADD_FAILURE() << "no exception; expected one mentioning " << parts.front();
  } catch (const c10::Error& e) {
    const std::string msg = e.what();
    for (const auto& p : parts) EXPECT_NE(msg.find(p), std::string::npos) << "'" << p << "' not in: " << msg;
  }
}

// A minimal tensor-file writer (the format of den/io/tensor_file.h): fields of float32 or uint8 data.
struct OutField {
  std::string name;
  uint8_t dtype;  // 1 uint8, 10 float32, or any code for raw bytes
  std::vector<uint64_t> shape;
  std::vector<uint8_t> data;
};
template <class T>
inline void put(std::vector<uint8_t>& b, T v) {
  const auto* p = reinterpret_cast<const uint8_t*>(&v);
  b.insert(b.end(), p, p + sizeof(T));
}
inline std::vector<uint8_t> encode_tensor_file(const std::vector<OutField>& fields) {
  std::vector<uint8_t> b = {'t', 'e', 'n', 's', 'o', 'r', '_', 'f', 'i', 'l', 'e', 0, 1, 0};
  put<uint32_t>(b, static_cast<uint32_t>(fields.size()));
  size_t header = b.size();
  for (const auto& f : fields) header += 2 + f.name.size() + 2 + 1 + 8 + 8 * f.shape.size();
  uint64_t offset = header;
  for (const auto& f : fields) {
    put<uint16_t>(b, static_cast<uint16_t>(f.name.size()));
    b.insert(b.end(), f.name.begin(), f.name.end());
    put<uint16_t>(b, static_cast<uint16_t>(f.shape.size()));
    put<uint8_t>(b, f.dtype);
    put<uint64_t>(b, offset);
    for (auto s : f.shape) put<uint64_t>(b, s);
    offset += f.data.size();
  }
  for (const auto& f : fields) b.insert(b.end(), f.data.begin(), f.data.end());
  return b;
}
inline OutField float_field(const std::string& name, const torch::Tensor& t) {
  auto c = t.to(torch::kFloat32).contiguous();
  OutField f{name, 10, {}, {}};
  for (auto s : c.sizes()) f.shape.push_back(static_cast<uint64_t>(s));
  const auto* p = reinterpret_cast<const uint8_t*>(c.data_ptr<float>());
  f.data.assign(p, p + 4 * c.numel());
  return f;
}

// Uniform directions on the upper hemisphere, [n, 3] float64.
inline torch::Tensor hemisphere(int64_t n, uint64_t seed) {
  auto gen = at::detail::createCPUGenerator(seed);
  auto z = torch::rand({n}, gen, torch::kFloat64) * 0.999 + 0.001;  // off the horizon, where f is cut to 0
  auto phi = torch::rand({n}, gen, torch::kFloat64) * (2 * kPi);
  auto r = torch::sqrt(1 - z * z);
  return torch::stack({r * torch::cos(phi), r * torch::sin(phi), z}, 1);
}

// Linear interpolation of a table over u_k = k / (n - 1), held at the ends (the ndf / sigma rows).
inline double interp_u(const std::vector<double>& row, double u) {
  const int64_t n = static_cast<int64_t>(row.size());
  const double t = std::clamp(u, 0.0, 1.0) * static_cast<double>(n - 1);
  const int64_t k = std::min<int64_t>(static_cast<int64_t>(t), n - 2);
  return row[k] + (t - static_cast<double>(k)) * (row[k + 1] - row[k]);
}

inline std::vector<double> to_vector(const torch::Tensor& t) {
  auto c = t.to(torch::kFloat64).contiguous();
  return std::vector<double>(c.data_ptr<double>(), c.data_ptr<double>() + c.numel());
}

inline double quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[static_cast<size_t>(q * static_cast<double>(v.size() - 1))];
}

}  // namespace den::test

#define REQUIRE_RGL()                                              \
  if (!std::filesystem::is_directory(den::test::rgl_dir()))        \
  GTEST_SKIP() << "RGL data not found at " << den::test::rgl_dir() \
               << " (../shared is absent): skipping the real-data test"
