#pragma once
// A closing exact step for a fit on den's tabulated model: every point's blend weights solved again under the
// fit's bases, pulled towards the fit's own weights by a ridge whose strength a validation split of the
// training images chooses.
//
//   z_p(lambda) = argmin of  ||R_p z - I_p||^2 + lambda s_p ||z - z0_p||^2  over the simplex (or z >= 0),
//
// R_p [m C, n_c] the bases' renderings of point p's training observations (as IO's z step has them), z0_p the
// fit's weights (DEN's encoder output), s_p = trace(R_p^T R_p) / n_c so that lambda is free of the point's
// brightness. lambda = 0 is IO's z step; lambda -> infinity keeps z0. Solved exactly per point (an active set,
// den/solve/nonnegative_qp.h) from the normal equations, in float64. Free in scale, a point's weights also carry
// its brightness (ACLS's weights are free so; DEN's encoder ends in a softmax): where the bases do not span a
// point's albedo, that lowers its error. The validation split chooses between the two as between the ridges.
//
// Why: DEN's encoder sees a point only through its n_c distances to the bases (Eq. 9), so its z is not each
// point's least-squares optimum under the bases it learnt; the exact solve is. Where the free optimum over-fits
// the training lights (one material under few highlight lights, as on the DiLiGenT balls), the validation split
// picks a large lambda or none: lambdas are scored by the squared error of every validation_every-th training
// image under weights solved from the others, over evenly spaced points (validation_points; the held-out images
// are never read), and the refinement is adopted only if the best lowers it by more than min_validation_gain
// against z0. The chosen lambda is then solved for every point from every training image.
#include <den/data/observations.h>
#include <den/model/tabulated_svbrdf.h>

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace den {

struct RefineWeightsOptions {
  RefineWeightsOptions() = default;
  /// The ridge strengths tried (relative, see above), each >= 0, best in decreasing order (each solve starts from
  /// the previous one's weights); 0 is the free least-squares optimum.
  TORCH_ARG(std::vector<double>, ridges) = std::vector<double>({0.1, 0.01, 0.0});
  /// The ridge is chosen on every (n_p / validation_points)-th point (0: all), so on validation_points to twice as
  /// many: one strength for the whole capture, which a sample decides as well as every point, at a fraction of
  /// the solves.
  TORCH_ARG(int64_t, validation_points) = 10000;
  /// Also try every ridge with z >= 0 free in scale (not on the simplex): a point's weights then also carry its
  /// brightness against the bases' (an albedo the n_c bases do not span). Chosen only where it validates best.
  TORCH_ARG(bool, free_scale) = true;
  /// Every validation_every-th training image validates (>= 2).
  TORCH_ARG(int64_t, validation_every) = 4;
  /// Adopted only if the validation squared error falls by more than this fraction against z0.
  TORCH_ARG(double, min_validation_gain) = 0.002;
  /// The step's time (0: none). When the ridge was chosen on a sample, the pass over every point goes chunk by
  /// chunk and stops where the next chunk would end past this; the points it did not reach keep z0
  /// (WeightRefinement::points_refined, why).
  TORCH_ARG(double, seconds) = 0;
};

struct WeightRefinement {
  torch::Tensor z;                    ///< [n_p, n_c] the refined weights (z0 itself when not adopted)
  bool adopted = false;
  double ridge = -1;                  ///< the chosen lambda (-1: none adopted)
  bool free_scale = false;            ///< the chosen weights are free in scale (z >= 0), not on the simplex
  double validation_sse_start = 0;    ///< validation squared error under z0
  std::vector<double> validation_sse; ///< per ridge of the options, in their order, on the simplex
  std::vector<double> validation_sse_free_scale;  ///< the same free in scale (empty without options.free_scale)
  /// Training MSE (all training images) under z0 and under z; measured only when adopted and every point was
  /// refined (-1 otherwise).
  double train_mse_start = -1;
  double train_mse = -1;
  int64_t validation_images = 0;
  int64_t validation_points = 0;      ///< the points the ridge was chosen on
  int64_t points_refined = 0;         ///< when adopted: the points given the refined weights (all but on a budget)
  std::string why;                    ///< the budget cut the pass short (or left no time for it): how ("" otherwise)
  double full_pass_s = -1;            ///< with a sample and adopted: the seconds of the pass over every point
  double seconds = 0;
  /// metrics.json's "refine_weights".
  nlohmann::json report(const std::vector<double>& ridges) const;
};

/// Refine z0 [n_p, n_c] (rows on the simplex) of a fit with bases `model` to the training observations `train`
/// (any floating dtype; solved in float64, z returned in z0's dtype). Fewer than 2 * validation_every training
/// images, or no point: nothing is adopted.
WeightRefinement refine_weights(const PreparedObservations& train, const TabulatedSvbrdf& model,
                                const torch::Tensor& z0, const RefineWeightsOptions& options = RefineWeightsOptions());

}  // namespace den
