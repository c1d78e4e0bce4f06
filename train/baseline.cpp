#include <train/baseline.h>

#include <train/init.h>

namespace den {

InitResult kmeans_start(const Observations& train, const BaselineOptions& options, const std::string& who) {
  auto brdf = options.brdf();
  const bool colocated = train.P.size(2) == 1;
  brdf.colocated(colocated);
  if (colocated) brdf.fresnel(false);
  return kmeans_start(train, prepare(train, brdf, who + ": train"), options);
}

InitResult kmeans_start(const Observations& train, const PreparedObservations& prepared,
                        const BaselineOptions& options) {
  return initialise_basis(train, prepared, options.n_c(), options.f0(), InitOptions().seed(options.seed()));
}

const torch::Tensor& state_entry(const std::map<std::string, torch::Tensor>& state, const std::string& key,
                                 const std::string& who) {
  auto it = state.find(key);
  TORCH_CHECK(it != state.end() && it->second.defined(), who, ": state has no field '", key, "'");
  return it->second;
}

}  // namespace den
