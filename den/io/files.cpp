#include <den/io/files.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>

#include <fcntl.h>
#include <unistd.h>

namespace den {
namespace {

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\f' || c == '\v'; }

std::string trim(const std::string& s) {
  size_t b = 0, e = s.size();
  while (b < e && is_space(s[b])) ++b;
  while (e > b && is_space(s[e - 1])) --e;
  return s.substr(b, e - b);
}

}  // namespace

std::string lower_extension(const std::string& path) {
  const auto slash = path.find_last_of('/');
  const auto dot = path.find_last_of('.');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return "";
  std::string ext = path.substr(dot + 1);
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext;
}

bool is_regular_file(const std::string& path) {
  std::error_code ec;
  return std::filesystem::is_regular_file(path, ec);
}

std::vector<TextLine> read_text_lines(const std::string& path) {
  std::ifstream in(path);
  TORCH_CHECK(in.good(), path, ": cannot open the file (", is_regular_file(path) ? "not readable" : "missing",
              ")");
  std::vector<TextLine> lines;
  std::string line;
  int64_t number = 0;
  while (std::getline(in, line)) {
    ++number;
    auto t = trim(line);
    if (!t.empty()) lines.push_back({number, std::move(t)});
  }
  TORCH_CHECK(!in.bad(), path, ": read error after line ", number);
  return lines;
}

torch::Tensor read_numeric_table(const std::string& path, int64_t columns, torch::ScalarType dtype) {
  TORCH_CHECK(columns >= 1, "read_numeric_table: columns must be >= 1, got ", columns);
  TORCH_CHECK(dtype == torch::kFloat32 || dtype == torch::kFloat64,
              "read_numeric_table: dtype must be float32 or float64, got ", dtype);
  const auto lines = read_text_lines(path);
  TORCH_CHECK(!lines.empty(), path, ": the file is empty; expected rows of ", columns, " numbers");
  std::vector<double> values;
  values.reserve(lines.size() * columns);
  for (const auto& line : lines) {
    const std::string& s = line.text;
    int64_t count = 0;
    size_t pos = 0;
    while (pos < s.size()) {
      while (pos < s.size() && (is_space(s[pos]) || s[pos] == ',')) ++pos;
      if (pos >= s.size()) break;
      size_t end = pos;
      while (end < s.size() && !is_space(s[end]) && s[end] != ',') ++end;
      const std::string token = s.substr(pos, end - pos);
      // strtod must consume the whole token: "1.5x" or "abc" is an error, not 1.5 or 0.
      char* stop = nullptr;
      errno = 0;
      const double v = std::strtod(token.c_str(), &stop);
      TORCH_CHECK(stop != token.c_str() && *stop == '\0' && errno != ERANGE && std::isfinite(v), path, " line ",
                  line.number, ": '", token, "' is not a finite number; expected ", columns, " numbers per row");
      values.push_back(v);
      ++count;
      pos = end;
    }
    TORCH_CHECK(count == columns, path, " line ", line.number, ": found ", count, " values; expected ", columns,
                " numbers per row");
  }
  const auto rows = static_cast<int64_t>(lines.size());
  return torch::from_blob(values.data(), {rows, columns}, torch::kFloat64).to(dtype).clone();
}

std::string temporary_path(const std::string& path) { return path + ".tmp"; }

namespace {

/// fsync of the file or folder at `path`; errno's message on failure ("" on success).
std::string sync_path(const std::string& path, bool folder) {
  const int fd = ::open(path.c_str(), (folder ? O_DIRECTORY : 0) | O_RDONLY | O_CLOEXEC);
  if (fd < 0) return std::strerror(errno);
  const int rc = ::fsync(fd);
  const int error = errno;
  ::close(fd);
  // A folder's fsync may be refused (EINVAL) on file systems that do not support it: nothing to make durable.
  if (rc != 0 && !(folder && error == EINVAL)) return std::strerror(error);
  return "";
}

std::string kept_note(const std::string& path) {
  return is_regular_file(path) ? "; the previous " + path + " is left as it was" : "; nothing was written";
}

}  // namespace

void commit_file(const std::string& temporary, const std::string& path) {
  const std::string synced = sync_path(temporary, false);
  if (!synced.empty()) {
    discard_file(temporary);
    TORCH_CHECK(false, path, ": cannot make the finished temporary ", temporary, " durable (fsync): ", synced,
                kept_note(path));
  }
  std::error_code ec;
  std::filesystem::rename(temporary, path, ec);
  if (ec) {
    discard_file(temporary);
    TORCH_CHECK(false, path, ": cannot move the finished temporary ", temporary, " into place: ", ec.message(),
                kept_note(path));
  }
  auto folder = std::filesystem::path(path).parent_path().string();
  sync_path(folder.empty() ? "." : folder, true);  // the rename itself durable; the file is whole either way
}

void write_file_atomically(const std::string& path, const std::string& bytes) {
  const std::string temporary = temporary_path(path);
  const int fd = ::open(temporary.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  TORCH_CHECK(fd >= 0, path, ": cannot create ", temporary, ": ", std::strerror(errno), kept_note(path));
  const char* p = bytes.data();
  size_t left = bytes.size();
  while (left > 0) {
    const ssize_t n = ::write(fd, p, left);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const std::string reason = n < 0 ? std::strerror(errno) : "the write made no progress";
      ::close(fd);
      discard_file(temporary);
      TORCH_CHECK(false, path, ": cannot write ", temporary, " (", bytes.size() - left, " of ", bytes.size(),
                  " bytes written): ", reason, kept_note(path));
    }
    p += n;
    left -= static_cast<size_t>(n);
  }
  if (::close(fd) != 0) {
    const std::string reason = std::strerror(errno);
    discard_file(temporary);
    TORCH_CHECK(false, path, ": cannot close ", temporary, ": ", reason, kept_note(path));
  }
  commit_file(temporary, path);
}

void discard_file(const std::string& temporary) noexcept {
  std::error_code ec;
  std::filesystem::remove(temporary, ec);
}

}  // namespace den
