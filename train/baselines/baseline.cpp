#include <den/train/baselines/baseline.h>

#include <den/train/init.h>
#include <den/util/interrupt.h>

namespace den {

InitResult kmeans_start(const PreparedObservations& train, const BaselineOptions& options) {
  return initialise_basis(train, options.n_c(), options.f0(),
                          InitOptions().seed(options.seed()).parallel(options.parallel()));
}

const char* budget_spent(const BaselineOptions& options, int64_t iterations, double seconds) {
  if (stop_requested()) return "stop request";
  if (options.max_iterations() > 0 && iterations >= options.max_iterations()) return "iterations";
  if (options.seconds() > 0 && seconds >= options.seconds()) return "seconds";
  return nullptr;
}

const torch::Tensor& state_entry(const std::map<std::string, torch::Tensor>& state, const std::string& key,
                                 const std::string& who) {
  auto it = state.find(key);
  TORCH_CHECK(it != state.end() && it->second.defined(), who, ": state has no field '", key, "'");
  return it->second;
}

}  // namespace den
