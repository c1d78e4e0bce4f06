#include <den/data/observation_file.h>

#include <den/io/files.h>

#include <nlohmann/json.hpp>

#include <ATen/Parallel.h>

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <functional>

namespace den {
namespace {
constexpr char kMagic[8] = {'D', 'E', 'N', 'O', 'B', 'S', '0', '2'};
constexpr int64_t kAlign = 4096;

int64_t align_up(int64_t x, int64_t to) { return (x + to - 1) / to * to; }

/// Bytes of one point's row of a field.
int64_t row_bytes(const ObservationFile::Field& f) {
  int64_t row = static_cast<int64_t>(c10::elementSize(f.dtype));
  for (int64_t d : f.row_shape) row *= d;
  return row;
}

/// The fields as the file stores them: every tensor of observation_fields, lookup indices as int32, the floating
/// ones in `stored` (the compute dtype, or half).
std::vector<std::pair<std::string, torch::Tensor>> file_fields(const PreparedObservations& p,
                                                                torch::ScalarType stored) {
  auto fields = observation_fields(p);
  for (auto& [name, t] : fields)
    t = is_lookup_index(name) ? t.to(torch::kInt32) : t.is_floating_point() ? t.to(stored) : t;
  return fields;
}

/// A field read from the file, in the fit's types: lookup indices int64, floating fields in `dtype`.
void set_file_field(PreparedObservations& p, const std::string& name, torch::Tensor t, torch::ScalarType dtype) {
  set_observation_field(p, name, is_lookup_index(name) ? t.to(torch::kInt64) : t.is_floating_point() ? t.to(dtype) : t);
}

nlohmann::json options_json(const BrdfOptions& b) {
  return {{"n_s", b.n_s()}, {"n_t", b.n_t()}, {"shadowing", b.shadowing()}, {"fresnel", b.fresnel()},
          {"colocated", b.colocated()}};
}

/// FNV-1a over bytes, continued from `h`.
uint64_t fnv(uint64_t h, const void* data, size_t n) {
  const auto* p = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 1099511628211ull;
  return h;
}

std::string system_reason() { return std::strerror(errno); }
}  // namespace

// ---------------------------------------------------------------------------------------------------------------
// Writing

struct ObservationFileWriter::State {
  std::string path, temporary;
  int fd = -1;
  int64_t n_p = 0, next = 0, m = 0, channels = 0, n_values = 0, max_valid = 0;
  PreparedObservations layout;
  std::vector<ObservationFile::Field> fields;
  std::vector<uint64_t> hashes;
  int64_t record_bytes = 0;
  torch::ScalarType stored = torch::kFloat32;  ///< of the floating fields
  bool finished = false;
};

ObservationFileWriter::ObservationFileWriter(const std::string& path, int64_t n_p, const PreparedObservations& layout,
                                             bool half_values)
    : state_(std::make_unique<State>()) {
  auto& s = *state_;
  TORCH_CHECK(n_p >= 1, "observation file ", path, ": n_p must be >= 1, got ", n_p);
  s.path = path;
  s.temporary = temporary_path(path);
  s.n_p = n_p;
  s.m = layout.m();
  s.channels = layout.channels();
  s.layout = layout;
  // Each point's record: its row of every field, each at an 8-byte-aligned offset within the record.
  s.stored = half_values ? torch::kHalf : layout.dtype();
  for (const auto& [name, t] : file_fields(layout, s.stored)) {
    ObservationFile::Field f{name, t.scalar_type(), t.sizes().slice(1).vec(), s.record_bytes};
    s.record_bytes = align_up(s.record_bytes + row_bytes(f), 8);
    s.fields.push_back(f);
    s.hashes.push_back(1469598103934665603ull);
  }
  const int64_t offset = kAlign + s.record_bytes * n_p;
  s.fd = ::open(s.temporary.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  TORCH_CHECK(s.fd >= 0, "observation file ", path, ": cannot create ", s.temporary, ": ", system_reason());
  if (::ftruncate(s.fd, offset) != 0) {
    const auto why = system_reason();
    ::close(s.fd);
    discard_file(s.temporary);
    TORCH_CHECK(false, "observation file ", path, ": cannot size ", s.temporary, " to ", offset, " bytes: ", why);
  }
}

ObservationFileWriter::~ObservationFileWriter() {
  if (state_ && !state_->finished) {
    if (state_->fd >= 0) ::close(state_->fd);
    discard_file(state_->temporary);
  }
}

namespace {
void write_all(int fd, const void* data, int64_t bytes, int64_t offset, const std::string& what) {
  const auto* p = static_cast<const char*>(data);
  while (bytes > 0) {
    const ssize_t n = ::pwrite(fd, p, static_cast<size_t>(std::min<int64_t>(bytes, int64_t{1} << 30)), offset);
    TORCH_CHECK(n > 0, what, ": writing failed: ", system_reason(),
                "; the temporary is removed and any previous file at the path is left as it was");
    p += n;
    bytes -= n;
    offset += n;
  }
}
}  // namespace

void ObservationFileWriter::append(const PreparedObservations& chunk) {
  auto& s = *state_;
  TORCH_CHECK(!s.finished, "observation file ", s.path, ": append after finish");
  TORCH_CHECK(chunk.m() == s.m && chunk.channels() == s.channels && chunk.dtype() == s.layout.dtype() &&
                  same_model_terms(chunk.terms.options, s.layout.terms.options),
              "observation file ", s.path, ": a chunk of m ", chunk.m(), ", ", chunk.channels(), " channels, ",
              chunk.dtype(), " does not match the file's m ", s.m, ", ", s.channels, " channels, ", s.layout.dtype());
  TORCH_CHECK(s.next + chunk.n_p() <= s.n_p, "observation file ", s.path, ": ", s.next + chunk.n_p(),
              " points appended, the file holds ", s.n_p);
  if (s.stored == torch::kHalf) check_half_range(chunk, "observation file " + s.path);
  const auto named = file_fields(chunk, s.stored);
  TORCH_CHECK(named.size() == s.fields.size(), "observation file ", s.path, ": the chunk's fields differ");
  const int64_t k = chunk.n_p();
  auto records = torch::zeros({k, s.record_bytes}, torch::kUInt8);
  for (size_t f = 0; f < named.size(); ++f) {
    const auto& field = s.fields[f];
    auto t = named[f].second.contiguous();
    TORCH_CHECK(named[f].first == field.name && t.scalar_type() == field.dtype &&
                    t.sizes().slice(1).vec() == field.row_shape,
                "observation file ", s.path, ": the chunk's field ", named[f].first, " differs from the first");
    const int64_t bytes = t.numel() * static_cast<int64_t>(t.element_size());
    s.hashes[f] = fnv(s.hashes[f], t.data_ptr(), static_cast<size_t>(bytes));
    if (k == 0) continue;
    auto as_bytes = torch::from_blob(t.data_ptr(), {k, row_bytes(field)}, torch::kUInt8);
    records.narrow(1, field.offset, row_bytes(field)).copy_(as_bytes);
  }
  write_all(s.fd, records.data_ptr(), k * s.record_bytes, kAlign + s.next * s.record_bytes,
            "observation file " + s.temporary);
  s.n_values += chunk.n_values();
  if (chunk.n_p() > 0) s.max_valid = std::max(s.max_valid, chunk.mask.sum(1).max().item<int64_t>());
  s.next += chunk.n_p();
}

void ObservationFileWriter::finish() {
  auto& s = *state_;
  TORCH_CHECK(s.next == s.n_p, "observation file ", s.path, ": ", s.next, " of ", s.n_p, " points appended");
  uint64_t h = 1469598103934665603ull;
  nlohmann::json fields = nlohmann::json::array();
  for (size_t k = 0; k < s.fields.size(); ++k) {
    const auto& f = s.fields[k];
    h = fnv(h, &s.hashes[k], sizeof s.hashes[k]);
    fields.push_back({{"name", f.name}, {"dtype", c10::toString(f.dtype)}, {"row_shape", f.row_shape},
                      {"offset", f.offset}});
  }
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(h));
  const nlohmann::json header = {{"format", "den-observations"}, {"version", 2}, {"record_bytes", s.record_bytes},
                                 {"n_p", s.n_p}, {"m", s.m}, {"channels", s.channels},
                                 {"dtype", c10::toString(s.layout.dtype())}, {"options", options_json(s.layout.terms.options)},
                                 {"n_values", s.n_values}, {"max_valid", s.max_valid}, {"hash", hex}, {"fields", fields}};
  const std::string text = header.dump();
  const uint64_t length = text.size();
  TORCH_CHECK(static_cast<int64_t>(8 + 8 + length) <= kAlign, "observation file ", s.path,
              ": the header (", length, " bytes) outgrew its block");
  write_all(s.fd, kMagic, 8, 0, "observation file " + s.temporary);
  write_all(s.fd, &length, 8, 8, "observation file " + s.temporary);
  write_all(s.fd, text.data(), static_cast<int64_t>(length), 16, "observation file " + s.temporary);
  const int fd = s.fd;
  s.fd = -1;
  if (::close(fd) != 0) {
    discard_file(s.temporary);
    TORCH_CHECK(false, "observation file ", s.temporary, ": closing failed: ", system_reason());
  }
  commit_file(s.temporary, s.path);
  s.finished = true;
}

void write_observation_file(const std::string& path, const PreparedObservations& data, bool half_values) {
  ObservationFileWriter w(path, data.n_p(), data, half_values);
  w.append(data);
  w.finish();
}

// ---------------------------------------------------------------------------------------------------------------
// Reading

namespace {

using Fail = std::function<void(const std::string&)>;

// The header's JSON text after the magic and its length (the file's first 4096-byte block).
std::string header_text(int fd, int64_t size, const Fail& fail) {
  char magic[8] = {};
  uint64_t length = 0;
  if (size < 16 || ::pread(fd, magic, 8, 0) != 8 || std::memcmp(magic, kMagic, 8) != 0)
    fail("not a den observation file (expected the magic DENOBS02 at its start)");
  if (::pread(fd, &length, 8, 8) != 8 || length > static_cast<uint64_t>(std::min<int64_t>(size - 16, kAlign - 16)))
    fail("the header length " + std::to_string(length) + " exceeds the file or its 4096-byte block");
  std::string text(length, '\0');
  if (::pread(fd, text.data(), length, 16) != static_cast<ssize_t>(length)) fail("the header cannot be read");
  return text;
}

// One entry of the header's "fields", checked against the file's m, channels and record size.
ObservationFile::Field header_field(const nlohmann::json& j, int64_t m, int64_t channels, int64_t record_bytes,
                                    const Fail& fail) {
  ObservationFile::Field x;
  x.name = j.at("name");
  if (!known_observation_field(x.name)) fail("unknown field '" + x.name + "'");
  const std::string t = j.at("dtype");
  if (t != "Float" && t != "Double" && t != "Half" && t != "Int" && t != "Bool")
    fail("field " + x.name + ": unknown dtype " + t);
  x.dtype = t == "Float" ? torch::kFloat32 : t == "Double" ? torch::kFloat64 : t == "Half" ? torch::kHalf
            : t == "Int" ? torch::kInt32 : torch::kBool;
  if (is_lookup_index(x.name) != (x.dtype == torch::kInt32) || (x.name == "mask") != (x.dtype == torch::kBool))
    fail("field " + x.name + ": dtype " + t + " is not its kind's (lookup indices Int, the mask Bool, values "
         "Float, Double or Half)");
  x.row_shape = j.at("row_shape").get<std::vector<int64_t>>();
  x.offset = j.at("offset");
  if (x.row_shape.empty() || x.row_shape.size() > 3 || x.row_shape[0] != m)
    fail("field " + x.name + ": rows must be [m] to [m, a, b] with m = " + std::to_string(m));
  int64_t elements = 1;  // kept below the record's size, so the product cannot overflow
  for (int64_t d : x.row_shape) {
    if (d < 1 || d > record_bytes || elements > record_bytes / d)
      fail("field " + x.name + ": a row of " + std::to_string(d) + " along one axis does not fit the " +
           std::to_string(record_bytes) + "-byte record");
    elements *= d;
  }
  const bool per_value = x.name == "target" || x.name == "radiance" || x.name == "rho_obs";
  const bool per_point = x.name == "dm_weight" || x.name == "mask";
  if ((per_value && x.row_shape != std::vector<int64_t>{m, channels}) ||
      (per_point && x.row_shape.size() != 1))
    fail("field " + x.name + ": rows of shape " + c10::Join(", ", x.row_shape) + ", expected [m" +
         (per_value ? ", channels]" : "]"));
  if (x.offset < 0 || x.offset % 8 != 0 || row_bytes(x) > record_bytes - x.offset)
    fail("field " + x.name + ": its row at offset " + std::to_string(x.offset) + " lies outside the " +
         std::to_string(record_bytes) + "-byte record");
  return x;
}

}  // namespace

std::shared_ptr<ObservationFile> ObservationFile::open(const std::string& path, Access access,
                                                       bool release_pages) {
  std::shared_ptr<ObservationFile> f(new ObservationFile());
  f->path_ = path;
  f->access_ = access;
  f->release_pages_ = release_pages;
  const int fd = ::open(path.c_str(), O_RDONLY);
  TORCH_CHECK(fd >= 0, "observation file ", path, ": cannot open: ", system_reason());
  f->fd_ = fd;  // closed by the destructor, also when a check below throws
  struct stat st {};
  ::fstat(fd, &st);
  const int64_t size = st.st_size;
  auto fail = [&](const std::string& why) { TORCH_CHECK(false, "observation file ", path, ": ", why); };
  try {
    const auto h = nlohmann::json::parse(header_text(fd, size, fail));
    f->n_p_ = h.at("n_p");
    f->m_ = h.at("m");
    f->channels_ = h.at("channels");
    f->record_bytes_ = h.at("record_bytes");
    const std::string dtype = h.at("dtype");
    if (dtype != "Float" && dtype != "Double") fail("dtype: expected Float or Double, got " + dtype);
    f->dtype_ = dtype == "Double" ? torch::kFloat64 : torch::kFloat32;
    const auto& o = h.at("options");
    f->options_ = BrdfOptions().n_s(o.at("n_s")).n_t(o.at("n_t")).shadowing(o.at("shadowing"))
                      .fresnel(o.at("fresnel")).colocated(o.at("colocated"));
    f->n_values_ = h.at("n_values");
    f->max_valid_ = h.at("max_valid");
    f->hash_ = h.at("hash");
    if (f->n_p_ < 1 || f->m_ < 1 || (f->channels_ != 1 && f->channels_ != 3) || f->record_bytes_ < 1)
      fail("n_p, m and record_bytes must be >= 1 and channels 1 or 3, got " + std::to_string(f->n_p_) + ", " +
           std::to_string(f->m_) + ", " + std::to_string(f->record_bytes_) + ", " + std::to_string(f->channels_));
    if (f->record_bytes_ > (size - kAlign) / f->n_p_)
      fail("its " + std::to_string(f->n_p_) + " records of " + std::to_string(f->record_bytes_) +
           " bytes lie outside the file's " + std::to_string(size) + " bytes (a truncated file?)");
    // In doubles: the header's counts are not yet known to be small enough to multiply as integers.
    const double most_values = static_cast<double>(f->n_p_) * static_cast<double>(f->max_valid_) *
                               static_cast<double>(f->channels_);
    if (f->max_valid_ < 0 || f->max_valid_ > f->m_ || f->n_values_ < 0 || static_cast<double>(f->n_values_) > most_values)
      fail("max_valid " + std::to_string(f->max_valid_) + " and n_values " + std::to_string(f->n_values_) +
           " must lie within [0, m] and [0, n_p x max_valid x channels]");
    for (const auto& j : h.at("fields")) {
      f->fields_.push_back(header_field(j, f->m_, f->channels_, f->record_bytes_, fail));
      if (f->fields_.back().dtype == torch::kHalf) f->half_values_ = true;
    }
  } catch (const nlohmann::json::exception& e) {
    fail(std::string("the header is malformed: ") + e.what());
  }
  for (const char* need : {"target", "radiance", "rho_obs", "dm_weight", "mask", "cosines", "h.index", "h.weight"}) {
    bool found = false;
    for (const auto& x : f->fields_) found = found || x.name == need;
    if (!found) fail(std::string("the field ") + need + " is missing");
  }
  if (access == Access::Map) {
    void* map = ::mmap(nullptr, static_cast<size_t>(size), PROT_READ, MAP_SHARED, fd, 0);
    if (map == MAP_FAILED) fail("cannot be memory-mapped: " + system_reason());
    f->map_ = static_cast<uint8_t*>(map);
    f->map_bytes_ = size;
    ::madvise(map, static_cast<size_t>(size), MADV_RANDOM);  // a batch's points are scattered: no read-ahead
  }
  return f;
}

ObservationFile::~ObservationFile() {
  if (map_) ::munmap(map_, static_cast<size_t>(map_bytes_));
  if (fd_ >= 0) ::close(fd_);
}

void ObservationFile::copy_mapped(int64_t first, int64_t count, uint8_t* out) const {
  std::memcpy(out, map_ + kAlign + first * record_bytes_, static_cast<size_t>(count * record_bytes_));
}

void ObservationFile::release_mapped() const {
  // The pages leave this process's resident set; the page cache keeps them, so the next touch is a minor fault.
  if (release_pages_) ::madvise(map_, static_cast<size_t>(map_bytes_), MADV_DONTNEED);
}
namespace {
void read_all(int fd, void* data, int64_t bytes, int64_t offset, const std::string& path) {
  auto* p = static_cast<char*>(data);
  while (bytes > 0) {
    const ssize_t n = ::pread(fd, p, static_cast<size_t>(std::min<int64_t>(bytes, int64_t{1} << 30)), offset);
    TORCH_CHECK(n > 0, "observation file ", path, ": reading ", bytes, " bytes at ", offset, " failed: ",
                n == 0 ? std::string("the file ended (was it truncated while in use?)") : system_reason());
    p += n;
    bytes -= n;
    offset += n;
  }
}
}  // namespace

PreparedObservations ObservationFile::assemble(const torch::Tensor& records) const {
  PreparedObservations p;
  p.terms.options = options_;
  const int64_t k = records.size(0);
  for (const auto& f : fields_) {
    std::vector<int64_t> shape{k};
    shape.insert(shape.end(), f.row_shape.begin(), f.row_shape.end());
    auto bytes = records.narrow(1, f.offset, row_bytes(f)).contiguous();
    set_file_field(p, f.name, f.dtype == torch::kBool ? bytes.view(shape).to(torch::kBool) : bytes.view(f.dtype).view(shape),
                   dtype_);
  }
  return p;
}

PreparedObservations ObservationFile::rows(const torch::Tensor& points_in) const {
  TORCH_CHECK(points_in.dim() == 1 && points_in.scalar_type() == torch::kInt64, "ObservationFile::rows: points ",
              "must be int64 [k], got ", points_in.sizes());
  auto points = points_in.contiguous();
  const int64_t k = points.numel();
  if (k > 0)
    TORCH_CHECK(points.min().item<int64_t>() >= 0 && points.max().item<int64_t>() < n_p_,
                "ObservationFile::rows: a point outside [0, ", n_p_, ") of ", path_);
  auto records = torch::empty({k, record_bytes_}, torch::kUInt8);
  const int64_t* pp = points.data_ptr<int64_t>();
  auto* out = records.data_ptr<uint8_t>();
  // One read (or copy out of the mapping) per point: its record is contiguous; from the page cache when the
  // file fits there.
  at::parallel_for(0, k, 64, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) {
      if (map_) copy_mapped(pp[i], 1, out + i * record_bytes_);
      else read_all(fd_, out + i * record_bytes_, record_bytes_, kAlign + pp[i] * record_bytes_, path_);
    }
  });
  if (map_) release_mapped();  // once per batch: each release walks the whole mapping and flushes the TLB
  return assemble(records);
}

PreparedObservations ObservationFile::range(int64_t begin, int64_t end) const {
  TORCH_CHECK(0 <= begin && begin <= end && end <= n_p_, "ObservationFile::range: [", begin, ", ", end,
              ") is outside [0, ", n_p_, ") of ", path_);
  auto records = torch::empty({end - begin, record_bytes_}, torch::kUInt8);
  if (map_) {
    copy_mapped(begin, end - begin, records.data_ptr<uint8_t>());
    release_mapped();
  } else {
    read_all(fd_, records.data_ptr(), (end - begin) * record_bytes_, kAlign + begin * record_bytes_, path_);
  }
  return assemble(records);
}

}  // namespace den
