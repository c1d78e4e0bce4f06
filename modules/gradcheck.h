#pragma once
// Gradient validation of the two custom layers (docs/design.md 4), in float64: each layer's explicit backward
// against autograd through the plain-tensor reference of the same forward (S and F held fixed), both against
// central finite differences, and the gap between the Eq. 11 gradient and the exact one (autograd through S).
#include <den/modules/layer_cases.h>

#include <functional>
#include <string>
#include <vector>

namespace den {

struct GradcheckOptions {
  GradcheckOptions() = default;
  TORCH_ARG(uint64_t, seed) = 1;
  TORCH_ARG(bool, extremes) = true;
  /// Step for the Eq. 11 forward: it is linear (RP) or quadratic (DM) in each entry of z and B*, so central
  /// differences carry no truncation error at any step, and a large step keeps round-off small where values
  /// are large (pixels of 1e4 give DM values of 1e12).
  TORCH_ARG(double, eps_linear) = 1e-1;
  /// Step for the exact forward, non-linear in B* through S: Richardson-extrapolated central differences.
  TORCH_ARG(double, eps_exact) = 1e-4;
  TORCH_ARG(double, tol_autograd) = 1e-9;
  TORCH_ARG(double, tol_fd) = 1e-5;
};

struct LayerCaseResult {
  std::string case_name;
  double rel_err_autograd = 0;  ///< explicit backward vs autograd through the reference
  double rel_err_fd = 0;        ///< explicit backward vs finite differences of the Eq. 11 forward
  double rel_err_exact_fd = 0;  ///< exact autograd gradient vs finite differences of the exact forward
  bool exact_fd_resolvable = true;  ///< see LayerCase; when false rel_err_exact_fd is reported but not judged
  /// How far Eq. 11's B* gradient is from the exact one (a modelling gap, not an error): entry-wise as
  /// max_relative_error (table samples that only S depends on make it reach 1), and norm-wise,
  /// |g_eq11 - g_exact| / |g_exact|.
  double eq11_vs_exact = 0;
  double eq11_vs_exact_norm = 0;
};

struct LayerReport {
  std::string layer;
  double max_rel_err_autograd = 0;
  double max_rel_err_fd = 0;
  double max_rel_err_exact_fd = 0;
  double max_eq11_vs_exact = 0;
  double max_eq11_vs_exact_norm = 0;
  double median_eq11_vs_exact_norm = 0;
  std::vector<LayerCaseResult> cases;
};

struct GradcheckReport {
  LayerReport reprojection;
  LayerReport distance_measure;
  bool passed = false;
};

/// The layer check_reprojection judges: I^ [n_p, m, C] of z [n_p, n_c] and B [n_s + 1, n_c, C] under `model`'s
/// S and the observations' terms, with its own backward.
using ReprojectionLayer = std::function<torch::Tensor(const torch::Tensor& z, const torch::Tensor& B,
                                                      const TabulatedSvbrdf& model, const PreparedObservations& obs)>;

/// Check one case (converted to float64): `layer` (default: den::reprojection, ReProjectionFunction's explicit
/// backward) against the references.
LayerCaseResult check_reprojection(const LayerCase& c, const GradcheckOptions& options,
                                   const ReprojectionLayer& layer = {});
LayerCaseResult check_distance_measure(const LayerCase& c, const GradcheckOptions& options);

/// The random batch and (with extremes) every extreme case, both layers.
GradcheckReport run_gradcheck(const GradcheckOptions& options);

}  // namespace den
