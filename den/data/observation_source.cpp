#include <den/data/observation_source.h>

#include <den/util/hash.h>

#include <cmath>

namespace den {

PreparedObservations ObservationSource::range(int64_t begin, int64_t end) const {
  return rows(torch::arange(begin, end, torch::kInt64));
}

int64_t InMemoryObservations::max_valid_per_point() const {
  return data_.n_p() > 0 ? data_.mask.sum(1).max().item<int64_t>() : 0;
}

std::string InMemoryObservations::hash() const {
  const auto& d = data_;
  return hash_tensors({d.target, d.radiance, d.rho_obs, d.dm_weight, d.mask, d.terms.h.index, d.terms.h.weight});
}

}  // namespace den

namespace den {

void check_half_range(const PreparedObservations& data, const std::string& what) {
  constexpr double kHalfMax = 65504.0;  // the largest finite half
  for (const auto& [name, t] : observation_fields(data)) {
    if (!t.is_floating_point() || t.numel() == 0) continue;
    const double largest = t.abs().max().item<double>();
    TORCH_CHECK(std::isfinite(largest) && largest <= kHalfMax, what, ": field ", name, " holds ", largest,
                ", beyond half precision's range (65504): store these observations in their own dtype");
  }
}

HalfObservations::HalfObservations(const PreparedObservations& data) : dtype_(data.dtype()) {
  check_half_range(data, "half-precision observations");
  stored_ = data.to(torch::kHalf);
  n_values_ = data.n_values();
  max_valid_ = InMemoryObservations(data).max_valid_per_point();
}

PreparedObservations HalfObservations::rows(const torch::Tensor& points) const {
  return stored_.select(points).to(dtype_);
}

std::string HalfObservations::hash() const { return InMemoryObservations(stored_).hash(); }

}  // namespace den
