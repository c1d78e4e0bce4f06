#pragma once
// Where a fit reads its prepared observations from, point rows at a time: in memory (a PreparedObservations, as
// it is or stored in half precision), or a file written once (den/data/observation_file.h) so that resident
// memory stays bounded whatever n_p x m is. The trainer, the k-means start and the evaluation read through this
// interface.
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

/// The observations stored in half precision: I, P and every field made from them (target, radiance, rho_obs,
/// dm_weight, cosines and the terms' weights, Fresnel and cosine factors; masks and lookup indices unchanged),
/// each batch converted back to `data`'s dtype as it is read. Half the memory of float32 storage; each value is
/// rounded to half's 11-bit significand (a relative error of at most 2^-11 = 4.9e-4). What a fit loses by it is
/// in docs/performance.md. Throws, naming the field, when a value exceeds half's range (65504).
class HalfObservations : public ObservationSource {
 public:
  explicit HalfObservations(const PreparedObservations& data);  ///< a copy of `data` in half precision
  int64_t n_p() const override { return stored_.n_p(); }
  int64_t m() const override { return stored_.m(); }
  int64_t channels() const override { return stored_.channels(); }
  torch::ScalarType dtype() const override { return dtype_; }
  const BrdfOptions& options() const override { return stored_.terms.options; }
  PreparedObservations rows(const torch::Tensor& points) const override;
  int64_t n_values() const override { return n_values_; }
  int64_t max_valid_per_point() const override { return max_valid_; }
  std::string hash() const override;  ///< of the half-precision values
  const PreparedObservations& stored() const { return stored_; }

 private:
  PreparedObservations stored_;
  torch::ScalarType dtype_;
  int64_t n_values_ = 0, max_valid_ = 0;
};

/// Throws, naming `what` and the field, when a floating field of `data` holds a value beyond half precision's
/// range (|x| > 65504) or one that is not finite.
void check_half_range(const PreparedObservations& data, const std::string& what);

}  // namespace den
