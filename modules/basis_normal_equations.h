#pragma once
// Each point's least squares for its blend weights under fixed bases, as normal equations: the exact z step of
// the alternating baselines and of den fit's closing weight refinement. One evaluation of the bases per
// observation (the layers' kernel, modules/detail/basis_kernel.h), summed per point in float64.
#include <den/data/observations.h>
#include <den/model/tabulated_svbrdf.h>

#include <torch/torch.h>

namespace den {

/// For every point x, with R_x [n_c, m C] the rendering of each basis alone (radiance * rho_c, zero where masked)
/// and I_x [m C] its pixels (zero where masked), so that the point's error is ||z R_x - I_x||^2:
/// H = R R^T [n_p, n_c, n_c], g = R I [n_p, n_c] and c = I.I [n_p], all float64.
struct BasisNormalEquations {
  torch::Tensor H, g, c;
};

/// The sums over every image of `obs`, and, with `validation_columns` ([m] of 0 and 1, any dtype), the same
/// sums over the images marked 1 only (`validation`); undefined otherwise. obs is read in the model's dtype.
struct BasisNormalEquationSplit {
  BasisNormalEquations all, validation;
};
BasisNormalEquationSplit basis_normal_equations(const TabulatedSvbrdf& model, const PreparedObservations& obs,
                                                const torch::Tensor& validation_columns = {});

}  // namespace den
