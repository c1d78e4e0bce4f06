#include <den/train/app/frontier.h>

#include <algorithm>
#include <sstream>

namespace den {

const std::vector<std::string>& frontier_methods() {
  static const std::vector<std::string> methods = [] {
    auto m = fit_methods();  // den fit's, then den's without one of its steps
    m.insert(m.end(), {"den-unrefined", "den-kmeans"});
    return m;
  }();
  return methods;
}

RunOptions frontier_run_options(const FrontierFit& f) {
  const auto& known = frontier_methods();
  if (std::find(known.begin(), known.end(), f.method()) == known.end()) {
    std::ostringstream list;
    for (const auto& m : known) list << (&m == &known.front() ? "" : ", ") << m;
    TORCH_CHECK(false, "den bench frontier: unknown method '", f.method(), "'; expected one of ", list.str());
  }
  TORCH_CHECK(f.budget() > 0, "den bench frontier: a budget must be positive, got ", f.budget());
  TORCH_CHECK(f.den_epochs() >= 0, "den bench frontier: --den-epochs must be >= 0, got ", f.den_epochs());
  const bool unrefined = f.method() == "den-unrefined", kmeans = f.method() == "den-kmeans";
  const std::string method = unrefined || kmeans ? "den" : f.method();
  auto trainer = TrainerOptions().seconds(f.budget()).seed(f.seed());
  if (method == "den" || method == "rden") {
    if (f.den_epochs() > 0) trainer.epochs(f.den_epochs());
  } else {
    trainer.epochs(kFrontierBaselineIterations);
  }
  return RunOptions()
      .data(f.data())
      .method(method)
      .refine_weights(!unrefined)
      .io_start(kmeans ? 0 : RunOptions().io_start())
      .trainer(trainer)
      .progress(false);
}

}  // namespace den
