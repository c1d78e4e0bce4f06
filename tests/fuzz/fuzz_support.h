#pragma once
// Shared by the libFuzzer harnesses (tests/fuzz/fuzz_*.cpp): each one writes the fuzzer's bytes to a file and
// calls a den loader on it, as a user's download would reach it. den's contract for bad input is a c10::Error
// whose message names the file; the harness checks that too: an error that does not name the file it came from
// aborts the run, as a crash, an ASan or UBSan report, a leak or an out-of-memory does.
#include <c10/util/Exception.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include <unistd.h>

namespace den::fuzz {

/// A scratch folder for this process (under TMPDIR, default /tmp), removed at exit.
inline const std::filesystem::path& scratch() {
  static const std::filesystem::path dir = [] {
    const char* t = std::getenv("TMPDIR");
    auto d = std::filesystem::path(t && *t ? t : "/tmp") / ("den-fuzz-" + std::to_string(::getpid()));
    std::filesystem::create_directories(d);
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(scratch(), ec);
    });
    return d;
  }();
  return dir;
}

/// Write `size` bytes to `path` (replacing it).
inline void write_bytes(const std::filesystem::path& path, const uint8_t* data, size_t size) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  if (!f) {
    std::fprintf(stderr, "fuzz: cannot write %s\n", path.c_str());
    std::abort();
  }
}

/// The corpus folder libFuzzer writes to (its first folder argument), or "" if none was given: the harnesses
/// whose inputs ../shared/data has no examples of put valid seeds of their own there at start.
inline std::filesystem::path corpus_folder(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (!arg.empty() && arg[0] != '-' && std::filesystem::is_directory(arg)) return arg;
  }
  return {};
}

/// Write a seed into the corpus folder (nothing without one).
inline void write_seed(int argc, char** argv, const std::string& name, const std::string& bytes) {
  const auto dir = corpus_folder(argc, argv);
  if (dir.empty()) return;
  write_bytes(dir / name, reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size());
}

/// The bytes of a file ("" if unreadable).
inline std::string read_bytes(const std::filesystem::path& path) {
  std::ifstream f(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

/// Run `load`; a c10::Error must name `file` (its file name at least). Anything else thrown is a finding too:
/// den's loaders report bad input as c10::Error.
template <class F>
void expect_clean(const std::filesystem::path& file, F&& load) {
  try {
    load();
  } catch (const c10::Error& e) {
    const std::string what = e.what_without_backtrace();
    if (what.find(file.filename().string()) == std::string::npos) {
      std::fprintf(stderr, "fuzz: the error does not name %s:\n%s\n", file.c_str(), what.c_str());
      std::abort();
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fuzz: %s raised a non-c10 exception: %s\n", file.c_str(), e.what());
    std::abort();
  }
}

}  // namespace den::fuzz
