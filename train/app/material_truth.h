#pragma once
// A texture-space fit against den synth's ground truth, in two figures: which true material each
// texel's dominant basis stands for, and how close the recovered NDF comes to the true material's.
#include <den/train/app/capture.h>
#include <den/train/fitted_svbrdf.h>

#include <nlohmann/json.hpp>

namespace den {

struct MaterialComparison {
  /// Fraction of points whose dominant basis (argmax z) maps to their dominant true material, under the
  /// one-to-one map from bases to materials that maximises that fraction (bases left unmapped count as wrong).
  double material_accuracy = 0;
  std::vector<int64_t> material_of_basis;  ///< [n_c]: the material each basis maps to, -1 if none
  /// Per true material: the median over its core points (true weight >= 0.99) of the relative L2 error over
  /// theta_h of the recovered blended NDF against the material's NDF, both normalised to integral D cos = 1 and
  /// averaged over colours. NaN where a fit has no tabulated NDF (DSC, ACLS) or a material has no core point.
  std::vector<double> ndf_rel_err;
  double ndf_rel_err_max = 0;  ///< the largest of those
};

/// z [n_p, n_c] and, for tabulated fits, B [n_s + 1, n_c, C] (undefined otherwise) against the capture's
/// material_weights [n_p, K] and material_ndfs [K, n_theta] at ndf_theta.
MaterialComparison compare_materials(const torch::Tensor& z, const torch::Tensor& B, const Capture& capture);

/// The comparison as metrics.json reports it (null when the capture has no material ground truth).
nlohmann::json material_metrics(const FittedSvbrdf& fit, const Capture& capture);

}  // namespace den
