#include <den/io/mat.h>

#include <den/io/files.h>
#include <den/util/checks.h>

#include <matio.h>

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>

namespace den {
namespace {

struct MatCloser {
  void operator()(mat_t* m) const {
    if (m != nullptr) Mat_Close(m);
  }
};
struct VarFreer {
  void operator()(matvar_t* v) const {
    if (v != nullptr) Mat_VarFree(v);
  }
};
using MatPtr = std::unique_ptr<mat_t, MatCloser>;
using VarPtr = std::unique_ptr<matvar_t, VarFreer>;

uint32_t swap32(uint32_t v) {
  return (v >> 24) | ((v >> 8) & 0xff00u) | ((v << 8) & 0xff0000u) | (v << 24);
}

// matio reads a truncated compressed variable without complaint (the missing part comes back as zeros), so
// walk the top-level data elements of a v5 file first: each tag's byte count must fit in the file.
void check_v5_structure(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  TORCH_CHECK(in.good(), path, ": cannot open the MAT-file");
  char header[128];
  in.read(header, sizeof(header));
  TORCH_CHECK(in.gcount() == 128 && std::strncmp(header, "MATLAB", 6) == 0, path,
              ": not a MATLAB v5/v7.3 MAT-file (no 'MATLAB' text header)");
  const bool v73 = static_cast<unsigned char>(header[124]) == 0x00 && static_cast<unsigned char>(header[125]) == 0x02;
  const bool v73_be = static_cast<unsigned char>(header[124]) == 0x02 && static_cast<unsigned char>(header[125]) == 0x00;
  if (v73 || v73_be) return;  // HDF5 inside: the HDF5 library checks its own structure
  TORCH_CHECK((header[126] == 'I' && header[127] == 'M') || (header[126] == 'M' && header[127] == 'I'), path,
              ": bad MAT-file endian indicator; expected 'IM' or 'MI'");
  // 'IM' read byte by byte means the writer was little-endian.
  const bool file_le = header[126] == 'I';
  uint16_t probe = 1;
  unsigned char first = 0;
  std::memcpy(&first, &probe, 1);
  const bool swap = file_le != (first == 1);
  const auto size = static_cast<uint64_t>(std::filesystem::file_size(path));
  uint64_t offset = 128;
  while (offset < size) {
    TORCH_CHECK(offset + 8 <= size, path, ": truncated MAT-file (a partial data element tag at byte ", offset, ")");
    uint32_t tag[2];
    in.seekg(static_cast<std::streamoff>(offset));
    in.read(reinterpret_cast<char*>(tag), 8);
    TORCH_CHECK(in.gcount() == 8, path, ": read error at byte ", offset);
    const uint32_t type = swap ? swap32(tag[0]) : tag[0];
    const uint64_t bytes = swap ? swap32(tag[1]) : tag[1];
    TORCH_CHECK(offset + 8 + bytes <= size, path, ": truncated MAT-file (a data element at byte ", offset,
                " needs ", bytes, " bytes, the file has ", size - offset - 8, " left)");
    offset += 8 + bytes;
    // miCOMPRESSED (15) elements are not padded; others end on an 8-byte boundary.
    if (type != 15) offset = (offset + 7) / 8 * 8;
  }
}

MatPtr open_mat(const std::string& path) {
  TORCH_CHECK(is_regular_file(path), path, ": cannot read the MAT-file: no such file");
  check_v5_structure(path);
  MatPtr mat(Mat_Open(path.c_str(), MAT_ACC_RDONLY));
  TORCH_CHECK(mat != nullptr, path, ": matio cannot open it as a MAT-file");
  return mat;
}

std::vector<std::string> names_of(mat_t* mat) {
  std::vector<std::string> names;
  Mat_Rewind(mat);
  while (true) {
    VarPtr v(Mat_VarReadNextInfo(mat));
    if (v == nullptr) break;
    names.emplace_back(v->name != nullptr ? v->name : "");
  }
  Mat_Rewind(mat);
  return names;
}

std::string join(const std::vector<std::string>& names) {
  if (names.empty()) return "(none)";
  std::ostringstream os;
  for (size_t i = 0; i < names.size(); ++i) os << (i ? ", " : "") << names[i];
  return os.str();
}

torch::Tensor column_major_to_tensor(const matvar_t* v, torch::ScalarType type) {
  // A column-major H x W x ... array is the row-major array of the reversed dimensions: read it as that,
  // then reverse the axes back.
  TORCH_CHECK(v->data_size == static_cast<int>(c10::elementSize(type)), "MAT variable '", v->name,
              "': matio returned ", v->data_size, "-byte elements for a ", type, " array");
  std::vector<int64_t> reversed;
  for (int d = v->rank - 1; d >= 0; --d) reversed.push_back(static_cast<int64_t>(v->dims[d]));
  auto t = torch::from_blob(const_cast<void*>(v->data), reversed, type);
  std::vector<int64_t> order;
  for (int d = v->rank - 1; d >= 0; --d) order.push_back(d);
  return t.permute(order).to(torch::kFloat64).contiguous().clone();
}

const char* class_name(matio_classes c) {
  switch (c) {
    case MAT_C_CELL: return "cell";
    case MAT_C_STRUCT: return "struct";
    case MAT_C_OBJECT: return "object";
    case MAT_C_CHAR: return "char";
    case MAT_C_SPARSE: return "sparse";
    case MAT_C_FUNCTION: return "function";
    case MAT_C_OPAQUE: return "opaque";
    default: return "numeric";
  }
}

}  // namespace

std::vector<std::string> mat_variable_names(const std::string& path) {
  auto mat = open_mat(path);
  return names_of(mat.get());
}

torch::Tensor read_mat_array(const std::string& path, const std::string& name) {
  auto mat = open_mat(path);
  VarPtr v(Mat_VarRead(mat.get(), name.c_str()));
  TORCH_CHECK(v != nullptr, path, ": no variable '", name, "'; the file holds: ", join(names_of(mat.get())));
  const std::string what = path + ": variable '" + name + "'";
  TORCH_CHECK(v->isComplex == 0, what, " is complex; expected a real array");
  TORCH_CHECK(v->isLogical == 0, what, " is logical; expected a numeric array");
  TORCH_CHECK(v->rank >= 1 && v->dims != nullptr, what, " has no dimensions");
  size_t count = 1;
  for (int d = 0; d < v->rank; ++d) count *= v->dims[d];
  TORCH_CHECK(count == 0 || v->data != nullptr, what, " holds no data");
  if (count == 0) {
    std::vector<int64_t> dims(v->dims, v->dims + v->rank);
    return torch::zeros(dims, torch::kFloat64);
  }
  switch (v->class_type) {
    case MAT_C_DOUBLE: return column_major_to_tensor(v.get(), torch::kFloat64);
    case MAT_C_SINGLE: return column_major_to_tensor(v.get(), torch::kFloat32);
    case MAT_C_INT8: return column_major_to_tensor(v.get(), torch::kInt8);
    case MAT_C_UINT8: return column_major_to_tensor(v.get(), torch::kUInt8);
    case MAT_C_INT16: return column_major_to_tensor(v.get(), torch::kInt16);
    case MAT_C_INT32: return column_major_to_tensor(v.get(), torch::kInt32);
    case MAT_C_INT64: return column_major_to_tensor(v.get(), torch::kInt64);
    default:
      TORCH_CHECK(false, what, " is a ", class_name(v->class_type), " array (matio class ",
                  static_cast<int>(v->class_type),
                  "); expected double, single, int8, uint8, int16, int32 or int64");
  }
  return {};
}

void write_mat_arrays(const std::string& path, const std::vector<std::pair<std::string, torch::Tensor>>& arrays,
                      bool compress) {
  for (const auto& [name, t] : arrays) {
    TORCH_CHECK(!name.empty(), path, ": a variable name is empty");
    TORCH_CHECK(t.defined() && !t.is_complex() && t.scalar_type() != torch::kBool, path, ": variable '", name,
                "' must be a defined real numeric tensor");
  }
  const std::string tmp = temporary_path(path);
  discard_file(tmp);
  bool ok = true;
  std::string failed;
  {
    MatPtr mat(Mat_CreateVer(tmp.c_str(), nullptr, MAT_FT_MAT5));
    TORCH_CHECK(mat != nullptr, path, ": matio cannot create ", tmp);
    for (const auto& [name, t] : arrays) {
      std::vector<size_t> dims;
      for (int64_t d = 0; d < t.dim(); ++d) dims.push_back(static_cast<size_t>(t.size(d)));
      if (dims.empty()) dims = {1, 1};
      if (dims.size() == 1) dims.insert(dims.begin(), 1);
      // Column-major: reverse the axes, then lay out row-major.
      std::vector<int64_t> order;
      for (int64_t d = t.dim() - 1; d >= 0; --d) order.push_back(d);
      auto data = t.to(torch::kFloat64).permute(order).contiguous();
      VarPtr v(Mat_VarCreate(name.c_str(), MAT_C_DOUBLE, MAT_T_DOUBLE, static_cast<int>(dims.size()), dims.data(),
                             data.data_ptr<double>(), MAT_F_DONT_COPY_DATA));
      if (v == nullptr || Mat_VarWrite(mat.get(), v.get(), compress ? MAT_COMPRESSION_ZLIB : MAT_COMPRESSION_NONE) != 0) {
        ok = false;
        failed = name;
        break;
      }
    }
  }
  if (!ok) {
    discard_file(tmp);
    TORCH_CHECK(false, path, ": matio failed to write variable '", failed, "'");
  }
  commit_file(tmp, path);
}

}  // namespace den
