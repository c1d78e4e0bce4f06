#pragma once
// What the baselines den compares against DEN share (paper Sec. 5, docs/design.md 7): IO (Nam et al. 2018), DSC
// (discrete spatial clustering, Cook-Torrance per cluster) and ACLS (Alldrin et al. 2008). Each fits the
// prepared observations of a capture's training images and returns a FittedSvbrdf (train/fitted_svbrdf.h).
#include <den/train/distributed/data_parallel.h>
#include <den/train/fitted_svbrdf.h>
#include <den/util/interrupt.h>

#include <algorithm>
#include <chrono>
#include <functional>

namespace den {

struct BaselineOptions {
  BaselineOptions() = default;
  /// Number of bases (IO, ACLS) or clusters (DSC), >= 1.
  TORCH_ARG(int64_t, n_c) = 3;
  TORCH_ARG(uint64_t, seed) = 0;
  /// Wall-clock budget of the whole fit in seconds, its k-means start included (0: none); see Budget.
  TORCH_ARG(double, seconds) = 0.0;
  /// Iteration cap (0: none).
  TORCH_ARG(int64_t, max_iterations) = 100;
  /// Stop when the relative change of the training loss over one iteration falls below this.
  TORCH_ARG(double, tolerance) = 1e-4;
  /// Schlick F0 of the capture (IO's fixed Fresnel; DSC's starting value).
  TORCH_ARG(double, f0) = 0.04;
  /// Called after each iteration with the newest trace point (optional: progress output).
  TORCH_ARG(std::function<void(const TracePoint&)>, on_iteration) = nullptr;
  /// A data-parallel fit (train/distributed/data_parallel.h; ACLS only so far): the prepared observations given
  /// are this rank's shard; the normal equations and losses are summed over the ranks, every rank solves the
  /// same tables, and the fit returned holds every rank's points' weights. Default: one process.
  TORCH_ARG(DataParallel, parallel) = DataParallel();
};

/// A fit's wall-clock budget (BaselineOptions::seconds, 0: none), counted from the start of the fit call, its
/// k-means start included. The baselines' steps work in chunks of points and stop at the budget's end keeping
/// what they finished (a z or w step updates the points it reached; a table step solves the normal equations
/// of the chunks it accumulated, taken in a random order), so a fit ends within about one chunk of it.
class Budget {
 public:
  explicit Budget(double seconds) : seconds_(seconds), start_(std::chrono::steady_clock::now()) {}
  double elapsed() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }
  /// Whether less than `reserve` seconds are left (never without a budget), or a stop was requested
  /// (den/util/interrupt.h): the baselines end their step there as at the end of the budget.
  bool spent(double reserve = 0.0) const {
    return stop_requested() || (seconds_ > 0 && elapsed() + reserve >= seconds_);
  }
  double seconds() const { return seconds_; }
  /// The seconds left before only `reserve` remains, at least 1 ms; 0 without a budget (no limit, as
  /// solve_nonnegative_qp's max_seconds reads it).
  double time_limit(double reserve) const {
    return seconds_ > 0 ? std::max(1e-3, seconds_ - elapsed() - reserve) : 0.0;
  }

 private:
  double seconds_;
  std::chrono::steady_clock::time_point start_;
};

/// Why a baseline must stop after `iterations` iterations and `seconds` of fitting under options' caps
/// ("iterations" or "seconds"), or nullptr while both allow another iteration.
const char* budget_spent(const BaselineOptions& options, int64_t iterations, double seconds);

struct InitResult;

/// The k-means start every method shares (train/init.h, the same as DEN's): the per-point diffuse estimate,
/// k-means++ on it, and the initial tables for options.n_c() bases, under the options `train` was prepared with.
InitResult kmeans_start(const PreparedObservations& train, const BaselineOptions& options);

/// state.at(key) for a loader, or an error "<who>: state has no field '<key>'" when it is missing or undefined.
const torch::Tensor& state_entry(const std::map<std::string, torch::Tensor>& state, const std::string& key,
                                 const std::string& who);

}  // namespace den
