#pragma once
// Typed access to the fields of a JSON document with messages that name the file and the field's path, e.g.
// "scene.json: images[3].camera.fx: expected a positive number, got 0". Used by the capture and ground-truth
// readers, so every bad field is reported the same way.
#include <nlohmann/json.hpp>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace den {

/// A node of a parsed JSON document, with where it came from.
class JsonField {
 public:
  JsonField(const nlohmann::json& value, std::string file, std::string path)
      : value_(&value), file_(std::move(file)), path_(std::move(path)) {}

  /// Parse `path` as JSON; throws c10::Error naming the file for a missing file or a syntax error.
  static nlohmann::json parse_file(const std::string& path);

  bool has(const std::string& key) const;
  /// The member `key` (must exist).
  JsonField operator[](const std::string& key) const;
  /// The element `i` of an array.
  JsonField operator[](size_t i) const;
  size_t size() const;  ///< elements of an array (throws unless an array)

  double number() const;                 ///< a finite number
  double positive() const;               ///< a finite number > 0
  int64_t integer(int64_t min_value) const;  ///< an integer >= min_value
  std::string string() const;
  bool boolean() const;
  std::array<double, 3> vec3() const;    ///< an array of 3 finite numbers
  std::vector<double> numbers(size_t expected_size = 0) const;  ///< finite numbers (the size, if not 0)
  /// One of `choices`; returns its index.
  size_t choice(const std::vector<std::string>& choices) const;

  /// A c10::Error "file: path: message".
  [[noreturn]] void fail(const std::string& message) const;
  const nlohmann::json& value() const { return *value_; }
  const std::string& path() const { return path_; }

 private:
  void expect(bool ok, const char* what) const;
  const nlohmann::json* value_;
  std::string file_, path_;
};

}  // namespace den
