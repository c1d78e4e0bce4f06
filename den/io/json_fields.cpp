#include <den/io/json_fields.h>

#include <den/io/files.h>

#include <torch/torch.h>

#include <cmath>
#include <fstream>

namespace den {

nlohmann::json JsonField::parse_file(const std::string& path) {
  std::ifstream in(path);
  TORCH_CHECK(in.good(), path, ": cannot open the file (", is_regular_file(path) ? "not readable" : "missing", ")");
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    TORCH_CHECK(false, path, ": not valid JSON: ", e.what());
  }
}

void JsonField::fail(const std::string& message) const {
  TORCH_CHECK(false, file_, ": ", path_.empty() ? std::string("(top level)") : path_, ": ", message);
}

void JsonField::expect(bool ok, const char* what) const {
  if (!ok) fail(std::string("expected ") + what + ", got " + value_->dump());
}

bool JsonField::has(const std::string& key) const { return value_->is_object() && value_->contains(key); }

JsonField JsonField::operator[](const std::string& key) const {
  expect(value_->is_object(), "an object");
  const std::string path = path_.empty() ? key : path_ + "." + key;
  if (!value_->contains(key)) JsonField(*value_, file_, path).fail("missing (a required field)");
  return JsonField(value_->at(key), file_, path);
}

JsonField JsonField::operator[](size_t i) const {
  expect(value_->is_array(), "an array");
  TORCH_CHECK(i < value_->size(), file_, ": ", path_, ": index ", i, " out of range");
  return JsonField(value_->at(i), file_, path_ + "[" + std::to_string(i) + "]");
}

size_t JsonField::size() const {
  expect(value_->is_array(), "an array");
  return value_->size();
}

double JsonField::number() const {
  expect(value_->is_number(), "a number");
  const double v = value_->get<double>();
  expect(std::isfinite(v), "a finite number");
  return v;
}

double JsonField::positive() const {
  const double v = number();
  expect(v > 0, "a positive number");
  return v;
}

int64_t JsonField::integer(int64_t min_value) const {
  expect(value_->is_number_integer(), "an integer");
  const int64_t v = value_->get<int64_t>();
  if (v < min_value) fail("expected an integer >= " + std::to_string(min_value) + ", got " + value_->dump());
  return v;
}

std::string JsonField::string() const {
  expect(value_->is_string(), "a string");
  return value_->get<std::string>();
}

bool JsonField::boolean() const {
  expect(value_->is_boolean(), "true or false");
  return value_->get<bool>();
}

std::vector<double> JsonField::numbers(size_t expected_size) const {
  expect(value_->is_array(), "an array of numbers");
  if (expected_size != 0 && value_->size() != expected_size)
    fail("expected an array of " + std::to_string(expected_size) + " numbers, got " + value_->dump());
  std::vector<double> out;
  out.reserve(value_->size());
  for (size_t i = 0; i < value_->size(); ++i) out.push_back((*this)[i].number());
  return out;
}

std::array<double, 3> JsonField::vec3() const {
  const auto v = numbers(3);
  return {v[0], v[1], v[2]};
}

size_t JsonField::choice(const std::vector<std::string>& choices) const {
  const std::string s = string();
  for (size_t i = 0; i < choices.size(); ++i)
    if (s == choices[i]) return i;
  std::string list;
  for (const auto& c : choices) list += (list.empty() ? "\"" : ", \"") + c + "\"";
  fail("expected one of " + list + ", got \"" + s + "\"");
}

}  // namespace den
