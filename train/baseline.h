#pragma once
// The common face of every SVBRDF estimator den compares (paper Sec. 5, DESIGN.md 7): DEN itself and the
// baselines IO (Nam et al. 2018), DSC (discrete spatial clustering, Cook-Torrance per cluster) and ACLS
// (Alldrin et al. 2008). Each fits the observations of a capture's training images and returns a FittedSvbrdf:
// per-point weights over n_c bases that can render the same points under any other images' geometry, so that
// metrics, held-out images and outputs are computed the same way for every method.
#include <den/data/observations.h>

#include <nlohmann/json.hpp>

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace den {

/// One point of a convergence curve: training MSE (over all valid training values, linear [0, 1]) reached
/// after `seconds` of fitting.
struct TracePoint {
  double seconds = 0;
  double mse = 0;
};

class FittedSvbrdf {
 public:
  virtual ~FittedSvbrdf() = default;
  /// "den", "rden", "io", "dsc" or "acls".
  virtual std::string method() const = 0;
  /// Number of bases (DSC: clusters).
  virtual int64_t n_c() const = 0;
  /// I^ [n_p, m', C] of the fitted points under the geometry of `obs` (same points and order as the training
  /// observations, any images), zero where obs.M is false; dtype of obs.I.
  virtual torch::Tensor render(const Observations& obs) const = 0;
  /// Per-point blend weights [n_p, n_c] (DSC: one-hot cluster membership), float64 or float32.
  virtual torch::Tensor weights() const = 0;
  /// The bases' parameters as JSON (written to basis.json by den fit).
  virtual nlohmann::json parameters() const = 0;
  /// Every tensor needed to rebuild the fit (saved to the output folder; load_baseline reads it back).
  virtual std::map<std::string, torch::Tensor> state() const = 0;

  /// Training MSE against wall time, one point per iteration (the first at the initialisation).
  std::vector<TracePoint> trace;
  /// Why fitting stopped: "converged", "seconds" or "iterations".
  std::string stop_reason;
  int64_t iterations = 0;
};

struct BaselineOptions {
  BaselineOptions() = default;
  /// Number of bases (IO, ACLS) or clusters (DSC), >= 1.
  TORCH_ARG(int64_t, n_c) = 3;
  TORCH_ARG(uint64_t, seed) = 0;
  /// Wall-clock budget of fitting in seconds (0: none), checked after each iteration.
  TORCH_ARG(double, seconds) = 0.0;
  /// Iteration cap (0: none).
  TORCH_ARG(int64_t, max_iterations) = 100;
  /// Stop when the relative change of the training loss over one iteration falls below this.
  TORCH_ARG(double, tolerance) = 1e-4;
  /// Schlick F0 of the capture (IO's fixed Fresnel; DSC's starting value).
  TORCH_ARG(double, f0) = 0.04;
  /// The reflectance model's options (n_s, shadowing, Fresnel), as the capture needs them (IO).
  TORCH_ARG(BrdfOptions, brdf) = BrdfOptions();
  /// Called after each iteration with the newest trace point (optional: progress output).
  TORCH_ARG(std::function<void(const TracePoint&)>, on_iteration) = nullptr;
};

struct InitResult;

/// The k-means start every method shares (train/init.h, the same as DEN's): the per-point diffuse estimate,
/// k-means++ on it, and the initial tables, for options.n_c() bases under options.brdf() (made co-located,
/// without Fresnel, when P is [n_p, m, 1]); `who` names the caller in errors.
InitResult kmeans_start(const Observations& train, const BaselineOptions& options, const std::string& who);

/// The same start from observations the caller has prepared already (under options equivalent to the above).
InitResult kmeans_start(const Observations& train, const PreparedObservations& prepared,
                        const BaselineOptions& options);

/// state.at(key) for a loader, or an error "<who>: state has no field '<key>'" when it is missing or undefined.
const torch::Tensor& state_entry(const std::map<std::string, torch::Tensor>& state, const std::string& key,
                                 const std::string& who);

}  // namespace den
