#include <den/data/observation_source.h>

#include <den/util/hash.h>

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
