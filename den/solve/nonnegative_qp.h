#pragma once
// Batched convex quadratic programs with non-negativity, the small exact solves of the IO and ACLS baselines:
//
//   minimise  1/2 x^T H x - g^T x   subject to  x >= 0            (NonnegativeQp::Bounds)
//                                    or x >= 0, sum(x) = 1         (NonnegativeQp::Simplex)
//
// for a batch of independent problems. H [B, K, K] symmetric positive semi-definite (the normal matrix A^T A of
// a least-squares problem; a tiny ridge is added internally where it is singular), g [B, K] (A^T b). Solved by
// an active-set method to the KKT conditions (not by a general-purpose gradient optimiser), float64 advised.
#include <torch/torch.h>

namespace den {

enum class NonnegativeQp { Bounds, Simplex };

struct QpResult {
  torch::Tensor x;           ///< [B, K] the minimisers (x >= 0; rows sum to 1 for Simplex)
  int64_t iterations = 0;    ///< active-set iterations used (the largest over the batch)
  bool converged = true;     ///< every problem solved to the KKT conditions (false: out of iterations or time)
  double kkt_residual = 0;   ///< largest violation of the KKT conditions over the batch, relative to max|g| (below)
};

/// x0 [B, K] (optional, feasible or not): a warm start, e.g. the previous alternation's solution. Bounds reads
/// only its support (x_i > 0 starts free); Simplex starts from x0 clamped at 0 and normalised (uniform where
/// nothing is positive). max_iterations 0: 3 K + 10 (per method; Bounds problems that block pivoting has not
/// solved by then continue with the primal active-set method for as many again).
/// H, g (and x0) must be finite (float32 or float64; computed in float64, x returned in H's dtype); B = 0 is
/// allowed. kkt_residual: the largest over the batch of the gradient's sign or complementarity violation,
/// relative to max(max|g|, max|H x|) (the floor keeps g = 0 problems meaningful), and for Simplex |sum x - 1|;
/// it is measured with the caller's H (without the internal ridge). ~1e-15 at convergence.
/// max_seconds > 0: the solve stops before the first iteration that would start after that much wall time and
/// returns the last iterate, x >= 0 (rows on the simplex for Simplex), with converged false: a budgeted caller's
/// bound on a solve whose iterations it cannot count beforehand. 0: no limit.
QpResult solve_nonnegative_qp(const torch::Tensor& H, const torch::Tensor& g, NonnegativeQp kind,
                              const torch::Tensor& x0 = {}, int64_t max_iterations = 0, double max_seconds = 0);

}  // namespace den
