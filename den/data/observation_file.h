#pragma once
// Prepared observations in a file, written once, streamed for training: a fit reads each batch's points from
// the file (a point's rows of every field are one contiguous record), so the process holds one batch's rows
// whatever n_p x m is; the kernel's page cache keeps what fits of the file, outside the process. Two ways to
// read the records (ObservationFile::Access):
// - Read (default): one pread per point;
// - Map: the file memory-mapped (MADV_RANDOM: no read-ahead), each record copied out of the mapping. The pages a
//   mapping touches count in the process's resident set, and a fault maps more than the record: the whole
//   page-cache folio around it (up to 2 MiB). So after every batch (every rows() or range() call) the mapping's
//   pages are released from the process (MADV_DONTNEED; the page cache keeps them, the next touch is a minor
//   fault): resident memory stays within one batch's folios (at most 2 MiB per record) whatever the file's
//   size. Releasing after every record instead keeps less resident but is slower (docs/performance.md). A file
//   truncated while mapped ends the process with SIGBUS, where Read reports it: map only files nothing else
//   changes.
// Both give the same rows, bit for bit; their speed and peak memory are in docs/performance.md.
//
// Layout (little-endian): "DENOBS02", a uint64 header length, the header (JSON: n_p, m, channels, dtype, the
// model options, n_values, the hash, record_bytes, the fields with their dtype, row shape and offset within the
// record), padded to 4096 bytes, then n_p records of record_bytes each. Lookup indices are stored as int32, the
// values in the fit's dtype or in half precision (ObservationFileWriter's half_values).
#include <den/data/observation_source.h>

#include <memory>
#include <string>
#include <vector>

namespace den {

/// Writes an observation file from chunks of consecutive points, so that the whole capture need not be in
/// memory at once. The file appears at `path` only once finish() succeeds (written to a temporary, synced,
/// renamed); a writer destroyed before that removes its temporary.
class ObservationFileWriter {
 public:
  /// `n_p` points in all; `layout` (any PreparedObservations of the same m, channels, dtype and options: e.g.
  /// the first chunk) fixes the fields. `half_values`: the floating fields (I, P and what is made from them) are
  /// stored in half precision, half the bytes of float32, and read back in the layout's dtype (what a fit loses
  /// by it: docs/performance.md); a chunk with a value beyond half's range is refused, naming the field.
  ObservationFileWriter(const std::string& path, int64_t n_p, const PreparedObservations& layout,
                        bool half_values = false);
  ~ObservationFileWriter();
  ObservationFileWriter(const ObservationFileWriter&) = delete;
  ObservationFileWriter& operator=(const ObservationFileWriter&) = delete;
  /// The next chunk's points (in order, after those appended before).
  void append(const PreparedObservations& chunk);
  /// All n_p points appended: sync and rename into place.
  void finish();

 private:
  struct State;
  std::unique_ptr<State> state_;
};

/// write_observation_file(path, data): one chunk.
void write_observation_file(const std::string& path, const PreparedObservations& data, bool half_values = false);

class ObservationFile : public ObservationSource {
 public:
  enum class Access { Read, Map };
  /// Open `path`; throws c10::Error naming the file and the field when it is not a whole observation file.
  /// `release_pages` (Map): release the mapping's pages as records are read (false only to measure the
  /// mapping without it).
  static std::shared_ptr<ObservationFile> open(const std::string& path, Access access = Access::Read,
                                               bool release_pages = true);
  ~ObservationFile() override;

  int64_t n_p() const override { return n_p_; }
  int64_t m() const override { return m_; }
  int64_t channels() const override { return channels_; }
  torch::ScalarType dtype() const override { return dtype_; }
  const BrdfOptions& options() const override { return options_; }
  PreparedObservations rows(const torch::Tensor& points) const override;
  PreparedObservations range(int64_t begin, int64_t end) const override;
  int64_t n_values() const override { return n_values_; }
  int64_t max_valid_per_point() const override { return max_valid_; }
  std::string hash() const override { return hash_; }
  const std::string& path() const { return path_; }
  /// Whether the floating fields are stored in half precision (ObservationFileWriter's half_values).
  bool half_values() const { return half_values_; }
  int64_t record_bytes() const { return record_bytes_; }

  struct Field {
    std::string name;
    torch::ScalarType dtype;
    std::vector<int64_t> row_shape;  ///< the shape of one point's row
    int64_t offset = 0;              ///< bytes from the start of a point's record
  };

 private:
  ObservationFile() = default;
  /// The fields of k points from their records [k, record_bytes] (uint8).
  PreparedObservations assemble(const torch::Tensor& records) const;
  /// Copy `count` records starting at `first` out of the mapping (Map).
  void copy_mapped(int64_t first, int64_t count, uint8_t* out) const;
  /// The mapping's pages out of the resident set (Map, release_pages).
  void release_mapped() const;

  std::string path_;
  int fd_ = -1;
  Access access_ = Access::Read;
  uint8_t* map_ = nullptr;  ///< Map: the whole file, read-only
  int64_t map_bytes_ = 0;
  bool release_pages_ = true;
  int64_t n_p_ = 0, m_ = 0, channels_ = 0, n_values_ = 0, max_valid_ = 0, record_bytes_ = 0;
  torch::ScalarType dtype_ = torch::kFloat32;
  bool half_values_ = false;
  BrdfOptions options_;
  std::string hash_;
  std::vector<Field> fields_;
};

}  // namespace den
