#pragma once
// Where a fit reads its prepared observations from, point rows at a time: in memory (a PreparedObservations), or
// a file written once and mapped (den/data/observation_file.h) so that resident memory stays bounded whatever
// n_p x m is. The trainer, the k-means start and the evaluation read through this interface.
#include <den/data/observations.h>

#include <string>

namespace den {

class ObservationSource {
 public:
  virtual ~ObservationSource() = default;
  virtual int64_t n_p() const = 0;
  virtual int64_t m() const = 0;
  virtual int64_t channels() const = 0;
  virtual torch::ScalarType dtype() const = 0;
  /// The model options the observations were prepared for.
  virtual const BrdfOptions& options() const = 0;
  /// The rows of the points `points` (int64 [k], each in [0, n_p)), as a PreparedObservations of k points.
  virtual PreparedObservations rows(const torch::Tensor& points) const = 0;
  /// Points [begin, end): rows(arange(begin, end)), which a source may read faster.
  virtual PreparedObservations range(int64_t begin, int64_t end) const;
  /// Valid observation values (observations times channels) over all points: the MSE's denominator.
  virtual int64_t n_values() const = 0;
  /// The most valid observations of any point.
  virtual int64_t max_valid_per_point() const = 0;
  /// What a checkpoint's fingerprint holds of the data: the same for the same observations.
  virtual std::string hash() const = 0;
  /// All of the rows at once when they are in memory already (nullptr: read them in ranges).
  virtual const PreparedObservations* in_memory() const { return nullptr; }
};

/// A PreparedObservations as a source (no copy: it refers to `data`, which must outlive it).
class InMemoryObservations : public ObservationSource {
 public:
  explicit InMemoryObservations(const PreparedObservations& data) : data_(data) {}
  int64_t n_p() const override { return data_.n_p(); }
  int64_t m() const override { return data_.m(); }
  int64_t channels() const override { return data_.channels(); }
  torch::ScalarType dtype() const override { return data_.dtype(); }
  const BrdfOptions& options() const override { return data_.terms.options; }
  PreparedObservations rows(const torch::Tensor& points) const override { return data_.select(points); }
  int64_t n_values() const override { return data_.n_values(); }
  int64_t max_valid_per_point() const override;
  std::string hash() const override;
  const PreparedObservations* in_memory() const override { return &data_; }

 private:
  const PreparedObservations& data_;
};

}  // namespace den
