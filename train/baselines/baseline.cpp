#include <den/train/baselines/baseline.h>

#include <den/train/init.h>

namespace den {

InitResult kmeans_start(const PreparedObservations& train, const BaselineOptions& options) {
  return initialise_basis(train, options.n_c(), options.f0(), InitOptions().seed(options.seed()));
}

const torch::Tensor& state_entry(const std::map<std::string, torch::Tensor>& state, const std::string& key,
                                 const std::string& who) {
  auto it = state.find(key);
  TORCH_CHECK(it != state.end() && it->second.defined(), who, ": state has no field '", key, "'");
  return it->second;
}

}  // namespace den
