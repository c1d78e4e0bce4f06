#include <den/train/app/frontier.h>

#include <algorithm>
#include <sstream>

namespace den {
namespace {
/// A frontier method: a registry method (train/app/method.h), with or without DEN's optional steps.
struct FrontierMethod {
  std::string name;
  Method method;
  bool refine_weights = true;  ///< the closing refinement of the weights (RunOptions::refine_weights)
  bool io_start = true;        ///< RunOptions::io_start as den fit's default (false: none)
};

const std::vector<FrontierMethod>& frontier_registry() {
  static const std::vector<FrontierMethod> all = [] {
    std::vector<FrontierMethod> m;
    for (const auto& info : methods()) m.push_back({info.name, info.method});
    m.push_back({"den-unrefined", Method::Den, /*refine_weights=*/false});
    m.push_back({"den-kmeans", Method::Den, /*refine_weights=*/true, /*io_start=*/false});
    return m;
  }();
  return all;
}

const FrontierMethod& frontier_method(const std::string& name) {
  const auto& known = frontier_registry();
  const auto it = std::find_if(known.begin(), known.end(), [&](const FrontierMethod& m) { return m.name == name; });
  if (it == known.end()) {
    std::ostringstream list;
    for (const auto& m : known) list << (&m == &known.front() ? "" : ", ") << m.name;
    TORCH_CHECK(false, "den bench frontier: unknown method '", name, "'; expected one of ", list.str());
  }
  return *it;
}
}  // namespace

const std::vector<std::string>& frontier_methods() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> n;
    for (const auto& m : frontier_registry()) n.push_back(m.name);
    return n;
  }();
  return names;
}

RunOptions frontier_run_options(const FrontierFit& f) {
  const auto& m = frontier_method(f.method());
  TORCH_CHECK(f.budget() > 0, "den bench frontier: a budget must be positive, got ", f.budget());
  TORCH_CHECK(f.den_epochs() >= 0, "den bench frontier: --den-epochs must be >= 0, got ", f.den_epochs());
  auto trainer = TrainerOptions().seconds(f.budget()).seed(f.seed());
  if (method_info(m.method).den) {
    if (f.den_epochs() > 0) trainer.epochs(f.den_epochs());
  } else {
    trainer.epochs(kFrontierBaselineIterations);
  }
  return RunOptions()
      .data(f.data())
      .method(m.method)
      .refine_weights(m.refine_weights)
      .io_start(m.io_start ? RunOptions().io_start() : 0)
      .trainer(trainer)
      .progress(false);
}

}  // namespace den
