// Reader of Mitsuba's tensor files (src/core/tensor.cpp there), stricter than Mitsuba's: every read of the
// header and every field's data is bounds-checked against the file, so no input can read past the buffer.
#include <den/io/tensor_file.h>

#include <den/io/files.h>

#include <c10/util/Half.h>

#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <vector>

namespace den {
namespace {

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "tensor files are little-endian; so must the host be");

constexpr char kMagic[12] = {'t', 'e', 'n', 's', 'o', 'r', '_', 'f', 'i', 'l', 'e', '\0'};

// Mitsuba's Struct::Type codes as stored in the files: 1 UInt8, 2 Int8, 3 UInt16, 4 Int16, 5 UInt32, 6 Int32,
// 7 UInt64, 8 Int64, 9 Float16, 10 Float32, 11 Float64 (0 is Invalid).
int64_t dtype_size(uint8_t dtype) {
  static constexpr int64_t sizes[12] = {0, 1, 1, 2, 2, 4, 4, 8, 8, 2, 4, 8};
  return dtype < 12 ? sizes[dtype] : 0;
}

template <class T>
T load_le(const uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

// Bounds-checked reading of the header.
struct Cursor {
  const std::vector<uint8_t>& bytes;
  const std::string& path;
  size_t pos = 0;

  const uint8_t* take(size_t n, const std::string& what) {
    TORCH_CHECK(n <= bytes.size() - pos, "read_tensor_file: ", path, ": truncated header: ", what, " needs ", n,
                " bytes at offset ", pos, ", the file has ", bytes.size());
    const uint8_t* p = bytes.data() + pos;
    pos += n;
    return p;
  }
  template <class T>
  T read(const std::string& what) {
    return load_le<T>(take(sizeof(T), what));
  }
};

// Element i of a stored type, widened to Out.
template <class T, class Out>
Out element(const uint8_t* p, int64_t i) {
  return static_cast<Out>(load_le<T>(p + sizeof(T) * i));
}
template <>
double element<c10::Half, double>(const uint8_t* p, int64_t i) {
  return static_cast<float>(c10::Half(load_le<uint16_t>(p + 2 * i), c10::Half::from_bits()));
}

template <class T, class Out>
void widen(const uint8_t* p, int64_t numel, void* out) {
  for (int64_t i = 0; i < numel; ++i) static_cast<Out*>(out)[i] = element<T, Out>(p, i);
}

// The field's elements, widened: floats to float64, integers to int64, uint8 kept. Indexed by dtype code.
using Widen = void (*)(const uint8_t*, int64_t, void*);
constexpr Widen kWiden[12] = {nullptr,
                              widen<uint8_t, uint8_t>,
                              widen<int8_t, int64_t>,
                              widen<uint16_t, int64_t>,
                              widen<int16_t, int64_t>,
                              widen<uint32_t, int64_t>,
                              widen<int32_t, int64_t>,
                              widen<uint64_t, int64_t>,
                              widen<int64_t, int64_t>,
                              widen<c10::Half, double>,
                              widen<float, double>,
                              widen<double, double>};

torch::Tensor decode(const uint8_t* p, uint8_t dtype, int64_t numel, const std::vector<int64_t>& shape,
                     const std::string& path, const std::string& name) {
  if (dtype == 7) {  // uint64: each value must fit int64
    for (int64_t i = 0; i < numel; ++i) {
      const auto v = load_le<uint64_t>(p + 8 * i);
      TORCH_CHECK(v <= static_cast<uint64_t>(std::numeric_limits<int64_t>::max()), "read_tensor_file: ", path,
                  ": field '", name, "': uint64 value ", v, " does not fit int64");
    }
  }
  const auto type = dtype == 1 ? torch::kUInt8 : dtype >= 9 ? torch::kFloat64 : torch::kInt64;
  auto t = torch::empty(shape, type);
  kWiden[dtype](p, numel, t.data_ptr());
  return t;
}

}  // namespace

std::map<std::string, torch::Tensor> read_tensor_file(const std::string& path) {
  TORCH_CHECK(is_regular_file(path), "read_tensor_file: ", path, ": no such file");
  std::ifstream in(path, std::ios::binary);
  TORCH_CHECK(in.good(), "read_tensor_file: ", path, ": cannot open the file");
  const std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  TORCH_CHECK(!in.bad(), "read_tensor_file: ", path, ": read error");
  const uint64_t file_size = bytes.size();

  Cursor cur{bytes, path};
  TORCH_CHECK(std::memcmp(cur.take(12, "the magic \"tensor_file\""), kMagic, 12) == 0, "read_tensor_file: ", path,
              ": bad magic (not a tensor file: the first 12 bytes are not \"tensor_file\\0\")");
  const auto major = cur.read<uint8_t>("the major version"), minor = cur.read<uint8_t>("the minor version");
  TORCH_CHECK(major == 1 && minor == 0, "read_tensor_file: ", path, ": version ", int(major), ".", int(minor),
              ", only 1.0 is supported");
  const auto n_fields = cur.read<uint32_t>("the field count");
  // Each field header takes at least 13 bytes: a count beyond that is a truncated (or corrupt) header.
  TORCH_CHECK(n_fields <= (file_size - cur.pos) / 13, "read_tensor_file: ", path, ": truncated header: ", n_fields,
              " fields cannot fit in the ", file_size - cur.pos, " bytes left");

  std::map<std::string, torch::Tensor> fields;
  for (uint32_t f = 0; f < n_fields; ++f) {
    const std::string field_no = "field #" + std::to_string(f);
    const auto name_length = cur.read<uint16_t>(field_no + "'s name length");
    const uint8_t* name_bytes = cur.take(name_length, field_no + "'s name");
    const std::string name(reinterpret_cast<const char*>(name_bytes), name_length);
    const std::string what = "field '" + name + "'";
    const auto rank = cur.read<uint16_t>(what + "'s rank");
    const auto dtype = cur.read<uint8_t>(what + "'s dtype");
    const auto offset = cur.read<uint64_t>(what + "'s offset");
    TORCH_CHECK(dtype_size(dtype) > 0, "read_tensor_file: ", path, ": ", what, ": unknown dtype code ", int(dtype),
                " (1-11: uint8, int8, uint16, int16, uint32, int32, uint64, int64, float16, float32, float64)");
    std::vector<int64_t> shape;
    uint64_t numel = 1;
    for (uint16_t d = 0; d < rank; ++d) {
      const auto s = cur.read<uint64_t>(what + "'s shape");
      // An element takes at least a byte: a count past the file size cannot be stored (and this bounds the
      // product, so it cannot overflow).
      // Each size on its own too: after a 0 the product stays 0, and a size past int64 would turn negative
      // (e.g. shape [0, 128, 1238481442832388, 2^64 - 3088432267580020726], a tests/fuzz/fuzz_tensor_file input).
      TORCH_CHECK(s <= file_size && (s == 0 || numel <= file_size / s), "read_tensor_file: ", path, ": ", what,
                  ": shape is larger than the file (", file_size, " bytes)");
      numel *= s;
      shape.push_back(static_cast<int64_t>(s));
    }
    const uint64_t n_bytes = numel * static_cast<uint64_t>(dtype_size(dtype));
    TORCH_CHECK(offset <= file_size && n_bytes <= file_size - offset, "read_tensor_file: ", path, ": ", what,
                ": data at offset ", offset, " (", n_bytes, " bytes) runs past the end of the file (", file_size,
                " bytes): truncated?");
    TORCH_CHECK(fields.count(name) == 0, "read_tensor_file: ", path, ": ", what, " appears twice");
    fields[name] = decode(bytes.data() + offset, dtype, static_cast<int64_t>(numel), shape, path, name);
  }
  return fields;
}

}  // namespace den
