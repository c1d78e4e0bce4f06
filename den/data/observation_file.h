#pragma once
// Prepared observations in a file, written once, streamed for training: a fit reads each batch's points from
// the file (one pread per point: a point's rows of every field are one contiguous record), so the process holds
// one batch's rows whatever n_p x m is; the kernel's page cache keeps what fits of the file, outside the process.
// (A memory mapping was measured first: its page faults map 64 KiB around every row, which put most of the file
// in the process's resident set and made an epoch 4.7x slower than in memory; README, "Scale".)
//
// Layout (little-endian): "DENOBS02", a uint64 header length, the header (JSON: n_p, m, channels, dtype, the
// model options, n_values, the hash, record_bytes, the fields with their dtype, row shape and offset within the
// record), padded to 4096 bytes, then n_p records of record_bytes each. Lookup indices are stored as int32.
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
  /// the first chunk) fixes the fields.
  ObservationFileWriter(const std::string& path, int64_t n_p, const PreparedObservations& layout);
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
void write_observation_file(const std::string& path, const PreparedObservations& data);

class ObservationFile : public ObservationSource {
 public:
  /// Open `path`; throws c10::Error naming the file and the field when it is not a whole observation file.
  static std::shared_ptr<ObservationFile> open(const std::string& path);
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

  std::string path_;
  int fd_ = -1;
  int64_t n_p_ = 0, m_ = 0, channels_ = 0, n_values_ = 0, max_valid_ = 0, record_bytes_ = 0;
  torch::ScalarType dtype_ = torch::kFloat32;
  BrdfOptions options_;
  std::string hash_;
  std::vector<Field> fields_;
};

}  // namespace den
