#pragma once
// The fits of `den bench frontier` (examples/cli/bench_frontier.cpp): one method at one budget. den's methods run
// as `den fit --seconds T` does, with den fit's defaults, its cap on epochs included (TrainerOptions::epochs):
// a default that stops at its cap before the budget ends is what a user of den fit gets. The baselines run
// without a cap on their iterations, so that each has the whole budget to reach its best.
#include <den/train/app/run.h>

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace den {

struct FrontierFit {
  FrontierFit() = default;
  FrontierFit(std::string method_, double budget_) : method_(std::move(method_)), budget_(budget_) {}
  /// den fit's methods by name (train/app/method.h), or den's without one of its steps: "den-unrefined" (no
  /// closing refinement of the weights), "den-kmeans" (no IO start).
  TORCH_ARG(std::string, method) = "den";
  TORCH_ARG(double, budget) = 100.0;  ///< seconds of the whole fit (RunOptions::trainer().seconds())
  TORCH_ARG(std::string, data) = "";
  TORCH_ARG(uint64_t, seed) = 0;
  /// den's methods' cap on epochs (0: den fit's default); a larger one lifts the cap (1000000: none in practice).
  TORCH_ARG(int64_t, den_epochs) = 0;
};

/// The iteration cap of the baselines' frontier fits (none in practice: the budget ends them).
constexpr int64_t kFrontierBaselineIterations = 1000000;

/// The methods FrontierFit::method takes: den fit's, then den's variants.
const std::vector<std::string>& frontier_methods();

/// The run_fit options of one frontier fit; refuses a method frontier_methods() does not list, naming it.
RunOptions frontier_run_options(const FrontierFit& fit);

}  // namespace den
