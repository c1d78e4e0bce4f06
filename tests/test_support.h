#pragma once
// Helpers shared by the test files.
#include <gtest/gtest.h>

#include <den/data/observations.h>

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <vector>
#include <system_error>
#include <unistd.h>

namespace den::test {

/// max |a - b| relative to max |b| (b's scale floored at 1e-300): how far a tensor is from its reference.
inline double relative_gap(const torch::Tensor& a, const torch::Tensor& b) {
  const double scale = std::max(1e-300, b.abs().max().item<double>());
  return (a - b).abs().max().item<double>() / scale;
}

/// A fresh directory under the system temp dir, named after the running test, removed with everything in it
/// at scope exit.
struct TempDir {
  std::filesystem::path path;
  explicit TempDir(const std::string& prefix = "den") {
    static std::atomic<int> counter{0};
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path = std::filesystem::temp_directory_path() /
           (prefix + "_" + std::to_string(::getpid()) + "_" + std::string(info ? info->name() : "x") + "_" +
            std::to_string(counter++));
    std::filesystem::remove_all(path);
    std::filesystem::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  std::string file(const std::string& name) const { return (path / name).string(); }
};

/// Observations prepared once, as den fit prepares a capture's split: under `options` (co-located without
/// Fresnel when P has one column).
inline den::PreparedObservations prepared(const den::Observations& obs, den::BrdfOptions options = den::BrdfOptions()) {
  if (obs.P.size(2) == 1) options.colocated(true).fresnel(false);
  return den::prepare(obs, options, "test");
}

/// f() throws c10::Error whose message contains every one of `parts`.
inline void expect_error_with(const std::function<void()>& f, const std::vector<std::string>& parts) {
  try {
    f();
    ADD_FAILURE() << "expected a c10::Error";
  } catch (const c10::Error& e) {
    const std::string msg = e.what_without_backtrace();
    for (const auto& p : parts) EXPECT_NE(msg.find(p), std::string::npos) << "message lacks '" << p << "': " << msg;
  }
}

inline void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

}  // namespace den::test
