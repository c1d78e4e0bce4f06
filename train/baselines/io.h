#pragma once
// IO: the iterative optimisation of Nam et al. 2018 as the DEN paper compares against it (Sec. 5.3, docs/design.md 7),
// on den's own reflectance model (the same tabulated B* [n_s + 1, n_c, C] as DEN, so the two differ only in how
// they are fitted). From the same k-means initialisation, alternate
//   - z step: per point, a non-negative least squares for z with sum(z) = 1, B* fixed (exact, batched);
//   - table step: one non-negative least squares for all NDF samples and k_d per colour channel, z fixed and S
//     and F held at the last pass's tables (exact on the normal equations), damped by a backtracking line search
//     on the true loss: with S held, the new tables change S, and a full step can raise the loss; a small
//     smoothness term on the tables keeps barely observed NDF bins from fitting noise (IoOptions);
// until the relative loss change over an alternation falls under options.tolerance(), max_iterations or the
// time budget.
#include <den/train/baselines/baseline.h>

namespace den {

struct IoOptions {
  IoOptions() = default;
  /// Weight of the NDF tables' second-difference smoothness in the table step, relative to the normal
  /// matrix's mean diagonal (0: none, the plain alternation). train/baselines/io.cpp says why.
  TORCH_ARG(double, smoothness) = 1e-4;
  /// Alternate z and table steps (true), or hold z as given and take table steps only (false: the exact
  /// table solve for another method's z, e.g. DEN's encoder, train/app/run.h).
  TORCH_ARG(bool, update_z) = true;
  /// Take table steps (true), or stop after the first z step with the tables as given (false: each point's
  /// exact z under another fit's tables, e.g. a subsample's: train/app/shadow_refine.h).
  TORCH_ARG(bool, update_tables) = true;
  /// Called after each complete z step with the tables it solved under and the weights it found ([n_s + 1, n_c,
  /// C] and [n_p, n_c], float64; this rank's points in a data-parallel fit), before the table step; returning
  /// false ends the fit there, with these tables and weights and the stop reason "caller". Optional: e.g. a
  /// validation split scoring each alternation's tables (train/app/io_start.h).
  TORCH_ARG(std::function<bool(const torch::Tensor& B, const torch::Tensor& z)>, after_z_step) = nullptr;
};

/// Fit IO to the prepared training observations (float32 or float64; solved in float64) under the options they
/// were prepared with. The result renders with den's tabulated model (train/tabulated_fit.h).
std::unique_ptr<FittedSvbrdf> fit_io(const PreparedObservations& train, const BaselineOptions& options,
                                     const IoOptions& io = IoOptions());

/// IO from a given start: B0 [n_s + 1, n_c, C], z0 [n_p, n_c] (rows on the simplex); options.n_c() is
/// ignored. fit_io calls it after the k-means initialisation.
std::unique_ptr<FittedSvbrdf> fit_io_from(const PreparedObservations& train, const torch::Tensor& B0,
                                          const torch::Tensor& z0, const BaselineOptions& options,
                                          const IoOptions& io = IoOptions());

}  // namespace den
