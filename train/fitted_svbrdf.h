#pragma once
// The common face of every fitted SVBRDF den reports on (paper Sec. 5): DEN's and IO's tabulated model
// (train/tabulated_fit.h), DSC's parametric one and ACLS's bivariate one (train/baselines/). Each holds per-point
// weights over n_c bases and renders the fitted points under any images' geometry, so that metrics, held-out
// images and outputs are computed the same way for every method.
#include <den/data/observations.h>

#include <nlohmann/json.hpp>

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
  /// I^ [n_p, m', C] of the fitted points under the geometry of `obs` (the same points and order as the
  /// training observations, any images, prepared with the options the fit was made under), zero where obs is
  /// masked; obs's dtype.
  virtual torch::Tensor render(const PreparedObservations& obs) const = 0;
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

}  // namespace den
