// Batched non-negative QPs (see the header). Two exact methods, both ending on an exact solve of the final
// free set F (fixed variables are 0, free variables solve the equality-constrained subproblem):
//   * Bounds: block principal pivoting (Kim & Park 2011, after Judice & Pires / Portugal, Judice & Vicente):
//     every iteration exchanges all infeasible indices at once, so the K ~ 1000 basis tables need ~5-20
//     K^3 solves instead of Lawson-Hanson's ~K; a backup rule (single pivot on the largest infeasible index,
//     Murty's rule) takes over when the number of infeasibilities stops decreasing, which guarantees
//     termination for positive definite H. Entries still unsolved after their budget finish with the primal
//     active-set method below, started from the clamped iterate.
//   * Simplex: a primal active-set method (Lawson-Hanson with the equality constraint), each subproblem the KKT
//     system [H_FF 1; 1^T 0] [x_F; t] = [g_F; 1]; the iterate stays feasible, every step adds one index or
//     removes the blocking ones.
// Batching: each problem keeps its own F as a bool mask; the solves are batched over [B, K, K] with the rows
// and columns of fixed variables replaced by identity rows (so x_i = 0 there), and converged problems are
// dropped from the working batch.
#include <den/solve/nonnegative_qp.h>

#include <chrono>
#include <cmath>
#include <den/util/checks.h>

#include <algorithm>
#include <functional>
#include <limits>
#include <tuple>

namespace den {
namespace {

// The relative ridge added to H: ridge = kRidge * mean(diag H) on the diagonal (kRidge itself if H = 0).
// Why: H = A^T A is only semi-definite (a basis or table cell with no data has a zero row and column), and both
// methods need every principal submatrix H_FF nonsingular (block pivoting's termination proof needs a
// P-matrix); the ridge also makes the minimiser unique (x_i = 0 for a variable without data, where g_i = 0).
// Size: 1e-12 of the mean curvature keeps the Cholesky factor of an exactly zero block positive while
// perturbing the factored system by ~1e-12 * cond relative; the iterative refinement of FreeSetSolver::solve
// then removes that bias (the answer is the unridged problem's wherever H_FF is nonsingular).
constexpr double kRidge = 1e-12;
// Tolerance of the sign tests (x_F < 0, a multiplier < 0), relative to the problem's scale (max|g|, max|Hx|):
// round-off of a K ~ 1000 float64 solve is ~1e-13 relative; a looser test would stop before the KKT point,
// a tighter one makes the methods chase round-off (pivoting on multipliers that are zero up to noise).
constexpr double kSignTol = 1e-12;

// Solves the working batch's problems restricted to their free sets. Holds the ridged matrices Hr [b, K, K] and
// the ridges [b], and reuses its buffers across iterations: at K ~ 1000 a fresh [b, K, K] temporary costs more
// than the Cholesky factorisation itself (the page faults of a new allocation, for every elementwise op), so the
// restricted matrix is built in place.
class FreeSetSolver {
 public:
  FreeSetSolver(torch::Tensor Hr, torch::Tensor ridge, bool simplex)
      : Hr_(std::move(Hr)), ridge_(std::move(ridge)), simplex_(simplex) {}

  /// H x for the problem's own (unridged) H: Hr x - ridge x. x [b, K].
  torch::Tensor apply(const torch::Tensor& x) const {
    return torch::bmm(Hr_, x.unsqueeze(2)).squeeze(2) - ridge_.unsqueeze(1) * x;
  }
  /// The ridged diagonal [b, K] (> 0).
  torch::Tensor diagonal() const { return torch::diagonal(Hr_, 0, 1, 2); }
  /// Keep only the problems `rows` (int64) of the working batch.
  void keep(const torch::Tensor& rows) {
    Hr_ = Hr_.index_select(0, rows);
    ridge_ = ridge_.index_select(0, rows);
    work_ = L_ = info_ = torch::Tensor();
  }

  /// x_F = H_FF^{-1} g_F (Bounds) or the KKT system [H_FF 1; 1^T 0] [x_F; t] = [g_F; 1] (Simplex; t in `t_out`
  /// [b], the equality's multiplier is -t), x_i = 0 off F. g [b, K], F [b, K] bool. The ridged system is
  /// factored (rows and columns of fixed variables replaced by identity rows, so x_i = 0 there), then two steps
  /// of iterative refinement against the unridged H remove the ridge's bias wherever H_FF is nonsingular (each
  /// step shrinks the error by ridge / (lambda + ridge) along an eigenvalue lambda); along an exact null
  /// direction the residual has no component (g = A^T b lies in the range), so nothing drifts.
  torch::Tensor solve(const torch::Tensor& g, const torch::Tensor& F, torch::Tensor* t_out) {
    const int64_t b = Hr_.size(0), K = Hr_.size(1), n = simplex_ ? K + 1 : K;
    if (!work_.defined()) {
      work_ = torch::empty({b, n, n}, Hr_.options());
      L_ = torch::empty_like(work_);
      info_ = torch::empty({b}, torch::kInt32);
      if (simplex_) work_.zero_();
    }
    auto f = F.to(Hr_.dtype());
    auto top = work_.narrow(1, 0, K).narrow(2, 0, K);
    top.copy_(Hr_);
    top.mul_(f.unsqueeze(2)).mul_(f.unsqueeze(1));
    torch::diagonal(top, 0, 1, 2).add_(1 - f);
    auto rhs = g * f;
    if (simplex_) {
      work_.select(2, K).narrow(1, 0, K).copy_(f);
      work_.select(1, K).narrow(1, 0, K).copy_(f);
      rhs = torch::cat({rhs, torch::ones({b, 1}, Hr_.options())}, 1);
    }
    rhs = rhs.unsqueeze(2);
    std::function<torch::Tensor(const torch::Tensor&)> solve_with;
    bool cholesky = false;
    if (!simplex_) {
      torch::linalg_cholesky_ex_out(L_, info_, work_);
      cholesky = info_.eq(0).all().item<bool>();
    }
    if (cholesky) {
      // Two triangular solves: LibTorch 1.13's cholesky_solve takes many times as long as they do at K ~ 1000
      // (more than the factorisation itself).
      auto L = L_, Lt = L_.transpose(1, 2);
      solve_with = [L, Lt](const torch::Tensor& r) {
        return torch::linalg_solve_triangular(Lt, torch::linalg_solve_triangular(L, r, false), true);
      };
    } else {
      // The KKT matrix is indefinite (Simplex), or H_FF is not positive definite to round-off despite the
      // ridge (a huge condition number): LU with pivoting, still exact.
      auto lu = torch::linalg_lu_factor(work_);
      auto LU = std::get<0>(lu), piv = std::get<1>(lu);
      solve_with = [LU, piv](const torch::Tensor& r) { return torch::linalg_lu_solve(LU, piv, r); };
    }
    // The unridged restricted matrix is work - ridge diag(f) (on the top-left block).
    auto ridge_f = torch::zeros({b, n, 1}, Hr_.options());
    ridge_f.narrow(1, 0, K).copy_((ridge_.unsqueeze(1) * f).unsqueeze(2));
    auto sol = solve_with(rhs);
    for (int step = 0; step < 2; ++step) sol = sol + solve_with(rhs - torch::bmm(work_, sol) + ridge_f * sol);
    sol = sol.squeeze(2);
    if (simplex_ && t_out) *t_out = sol.select(1, K);
    return sol.narrow(1, 0, K) * f;
  }

 private:
  torch::Tensor Hr_, ridge_;
  bool simplex_;
  torch::Tensor work_, L_, info_;  // the restricted (augmented) matrix, its Cholesky factor, LAPACK's info
};

// Problem scale for the sign tolerances and the residual: max(max|g|, max|Hx|), floored at the smallest normal
// number so that an all-zero problem divides by something.
torch::Tensor problem_scale(const torch::Tensor& Hx, const torch::Tensor& g) {
  return torch::maximum(g.abs().amax(1), Hx.abs().amax(1)).clamp_min(std::numeric_limits<double>::min());
}

// Per-problem KKT residual (see the header) of x for the original H: for Bounds, the gradient d = Hx - g must be
// 0 where x > 0 and >= 0 where x = 0; for Simplex the same for d - lambda with lambda = x^T d (the multiplier
// of sum x = 1, exact when complementarity holds), plus |sum x - 1|. Relative to problem_scale.
torch::Tensor kkt_residuals(const torch::Tensor& H, const torch::Tensor& g, const torch::Tensor& x, bool simplex) {
  auto Hx = torch::bmm(H, x.unsqueeze(2)).squeeze(2);
  auto d = Hx - g;
  torch::Tensor feas = torch::zeros({x.size(0)}, x.options());
  if (simplex) {
    d = d - (x * d).sum(1, true);
    feas = (x.sum(1) - 1).abs();
  }
  auto viol = torch::where(x > 0, d.abs(), (-d).clamp_min(0));
  auto r = viol.amax(1) / problem_scale(Hx, g);
  return torch::maximum(torch::maximum(r, feas), (-x).clamp_min(0).amax(1));
}

// The end of a solve's time (max_seconds), checked once per iteration; none when max_seconds is 0.
struct Deadline {
  bool set = false;
  std::chrono::steady_clock::time_point at;
  bool passed() const { return set && std::chrono::steady_clock::now() >= at; }
};

struct Outcome {
  torch::Tensor x;          // [B, K]
  torch::Tensor converged;  // [B] bool
  torch::Tensor iterations; // [B] int64
};

// Block principal pivoting for Bounds. Hr [B, K, K] the ridged matrices, ridge [B], F0 [B, K] bool: the
// initial free set.
Outcome block_pivoting(const torch::Tensor& Hr, const torch::Tensor& ridge, const torch::Tensor& g,
                       const torch::Tensor& F0, int64_t max_it, const Deadline& deadline) {
  const int64_t B = Hr.size(0), K = Hr.size(1);
  auto x_out = torch::zeros({B, K}, Hr.options());
  auto conv_out = torch::zeros({B}, torch::kBool);
  auto it_out = torch::full({B}, max_it, torch::kInt64);
  auto idx = torch::arange(B, torch::kInt64);  // working batch -> original index
  FreeSetSolver solver(Hr, ridge, false);
  auto gw = g, F = F0.clone();
  // Kim & Park's state: the smallest number of infeasibilities seen, and the full exchanges left before the
  // backup rule (3, their choice).
  auto ninf = torch::full({B}, K + 1, torch::kInt64);
  auto alpha = torch::full({B}, 3, torch::kInt64);
  auto position = torch::arange(1, K + 1, torch::kInt64);  // for "the largest infeasible index"
  torch::Tensor x_last;  // the last iterate of the problems not yet solved
  for (int64_t it = 0; it < max_it && idx.numel() > 0; ++it) {
    if (deadline.passed()) break;
    auto x = solver.solve(gw, F, nullptr);
    auto Hx = solver.apply(x);
    auto tol = (kSignTol * problem_scale(Hx, gw)).unsqueeze(1);
    auto y = Hx - gw;
    // Infeasible: a free variable below 0 or a fixed variable whose multiplier y is negative. x is compared
    // with the tolerance divided by the diagonal, i.e. in the units of the step that round-off of g causes.
    auto diag = solver.diagonal();
    auto V = (F & (x < -tol / diag)) | (~F & (y < -tol));
    auto nV = V.sum(1);
    auto done = nV.eq(0);
    if (done.any().item<bool>()) {
      auto d = done.nonzero().squeeze(1);
      auto orig = idx.index_select(0, d);
      x_out.index_copy_(0, orig, x.index_select(0, d).clamp_min(0));
      conv_out.index_fill_(0, orig, true);
      it_out.index_copy_(0, orig, torch::full({orig.numel()}, it + 1, torch::kInt64));
      auto keep = (~done).nonzero().squeeze(1);
      idx = idx.index_select(0, keep);
      solver.keep(keep);
      gw = gw.index_select(0, keep);
      F = F.index_select(0, keep);
      V = V.index_select(0, keep);
      nV = nV.index_select(0, keep);
      ninf = ninf.index_select(0, keep);
      alpha = alpha.index_select(0, keep);
      x = x.index_select(0, keep);
      if (idx.numel() == 0) break;
    }
    auto fewer = nV < ninf;
    auto full_exchange = fewer | (alpha >= 1);
    ninf = torch::where(fewer, nV, ninf);
    alpha = torch::where(fewer, torch::full_like(alpha, 3), torch::where(full_exchange, alpha - 1, alpha));
    auto last = (V.to(torch::kInt64) * position).argmax(1);
    auto single = torch::zeros_like(V).scatter_(1, last.unsqueeze(1), true);
    auto flip = torch::where(full_exchange.unsqueeze(1), V, single);
    F = F ^ flip;
    x_last = x;
  }
  // out of iterations or time: hand the clamped iterate to the fallback
  if (idx.numel() > 0 && x_last.defined()) x_out.index_copy_(0, idx, x_last.clamp_min(0));
  return {x_out, conv_out, it_out};
}

// Primal active-set method (Lawson-Hanson; with sum x = 1 for Simplex). Hr, ridge as above; x0 feasible [B, K].
Outcome primal_active_set(const torch::Tensor& Hr, const torch::Tensor& ridge, const torch::Tensor& g,
                          const torch::Tensor& x0, bool simplex, int64_t max_it, const Deadline& deadline) {
  const int64_t B = Hr.size(0);
  auto x_out = x0.clone();
  auto conv_out = torch::zeros({B}, torch::kBool);
  auto it_out = torch::full({B}, max_it, torch::kInt64);
  auto idx = torch::arange(B, torch::kInt64);
  FreeSetSolver solver(Hr, ridge, simplex);
  auto gw = g, x = x0.clone();
  auto F = x > 0;
  for (int64_t it = 0; it < max_it && idx.numel() > 0; ++it) {
    if (deadline.passed()) break;  // (each iterate is feasible and no worse than the last)
    torch::Tensor t;
    auto z = solver.solve(gw, F, &t);
    auto Hz = solver.apply(z);
    auto tol = (kSignTol * problem_scale(Hz, gw)).unsqueeze(1);
    auto diag = solver.diagonal();
    auto neg = F & (z <= 0);  // strictly: z_F must be positive to accept z (a zero would leave F at once)
    auto feasible = ~neg.any(1);
    // Feasible subproblem solution: x = z, then test the multipliers of the fixed variables.
    auto mu = Hz - gw;
    if (simplex) mu = mu + t.unsqueeze(1);  // the equality's multiplier is -t
    auto cand = ~F & (mu < -tol);
    auto done = feasible & ~cand.any(1);
    auto enter = mu.masked_fill(~cand, std::numeric_limits<double>::infinity()).argmin(1);
    // Infeasible: step from x towards z until the first free variable reaches 0; that one (and any tie)
    // leaves F. ratio_i = x_i / (x_i - z_i) over free i with z_i <= 0 (x_i - z_i > 0 there unless both are 0).
    auto denom = (x - z).clamp_min(std::numeric_limits<double>::min());
    auto ratio = torch::where(neg, x / denom, torch::full_like(x, std::numeric_limits<double>::infinity()));
    auto step = std::get<0>(ratio.min(1, true)).clamp(0, 1);
    auto x_step = x + step * (z - x);
    // Blocking indices: the minimum ratio up to round-off, or anything the step left at <= 0 (in units of the
    // step size that round-off of g causes, tol / diag).
    auto blocking = neg & ((ratio <= step * (1 + 1e-12)) | (x_step <= tol / diag));
    // (Where nothing may enter, enter is index 0 and the scatter writes F's own value back.)
    auto F_added = F.scatter(1, enter.unsqueeze(1), cand.any(1, true) | F.gather(1, enter.unsqueeze(1)));
    auto F_new = torch::where(feasible.unsqueeze(1), F_added, F & ~blocking);
    x = torch::where(feasible.unsqueeze(1), z, x_step.masked_fill(blocking, 0).clamp_min(0));
    F = F_new;
    if (done.any().item<bool>()) {
      auto d = done.nonzero().squeeze(1);
      auto orig = idx.index_select(0, d);
      x_out.index_copy_(0, orig, x.index_select(0, d));
      conv_out.index_fill_(0, orig, true);
      it_out.index_copy_(0, orig, torch::full({orig.numel()}, it + 1, torch::kInt64));
      auto keep = (~done).nonzero().squeeze(1);
      idx = idx.index_select(0, keep);
      solver.keep(keep);
      gw = gw.index_select(0, keep);
      F = F.index_select(0, keep);
      x = x.index_select(0, keep);
    }
  }
  if (idx.numel() > 0) x_out.index_copy_(0, idx, x);  // out of budget: the last feasible iterate
  return {x_out, conv_out, it_out};
}

// A feasible start for Simplex from any x0: clamp at 0 and normalise; uniform where nothing is left.
torch::Tensor simplex_start(const torch::Tensor& x0) {
  auto x = x0.clamp_min(0);
  auto s = x.sum(1, true);
  auto uniform = torch::full_like(x, 1.0 / static_cast<double>(x.size(1)));
  return torch::where(s > 0, x / s.clamp_min(std::numeric_limits<double>::min()), uniform);
}

}  // namespace

QpResult solve_nonnegative_qp(const torch::Tensor& H_in, const torch::Tensor& g_in, NonnegativeQp kind,
                              const torch::Tensor& x0_in, int64_t max_iterations, double max_seconds) {
  Deadline deadline;
  if (max_seconds > 0) {
    deadline.set = true;
    deadline.at = std::chrono::steady_clock::now() + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                                         std::chrono::duration<double>(max_seconds));
  }
  check_finite(H_in, "solve_nonnegative_qp: H");
  check_finite(g_in, "solve_nonnegative_qp: g");
  check_shape(H_in, "solve_nonnegative_qp: H", {-1, -1, -1}, "[B, K, K]");
  check_shape(g_in, "solve_nonnegative_qp: g", {H_in.size(0), H_in.size(1)}, "[B, K] (B, K of H)");
  TORCH_CHECK(H_in.size(2) == H_in.size(1), "solve_nonnegative_qp: H must be [B, K, K] (square), got ",
              shape_string(H_in));
  TORCH_CHECK(H_in.size(1) >= 1, "solve_nonnegative_qp: H must be [B, K, K] with K >= 1, got ", shape_string(H_in));
  TORCH_CHECK(max_iterations >= 0, "solve_nonnegative_qp: max_iterations must be >= 0, got ", max_iterations);
  TORCH_CHECK(std::isfinite(max_seconds) && max_seconds >= 0, "solve_nonnegative_qp: max_seconds must be finite and ",
              ">= 0, got ", max_seconds);
  const int64_t B = H_in.size(0), K = H_in.size(1);
  const bool simplex = kind == NonnegativeQp::Simplex;
  const auto out_dtype = H_in.scalar_type();
  // float64 throughout: the sign tolerances and the 1e-12 ridge assume it.
  auto H = H_in.to(torch::kFloat64);
  H = (H + H.transpose(1, 2)).mul_(0.5);  // symmetric by contract; averaging removes round-off asymmetry
  auto g = g_in.to(torch::kFloat64).contiguous();
  torch::Tensor x0;
  if (x0_in.defined()) {
    check_finite(x0_in, "solve_nonnegative_qp: x0");
    check_shape(x0_in, "solve_nonnegative_qp: x0", {B, K}, "[B, K] (B, K of H)");
    x0 = x0_in.to(torch::kFloat64);
  }
  if (max_iterations == 0) max_iterations = 3 * K + 10;
  QpResult result;
  if (B == 0) {
    result.x = torch::zeros({0, K}, g_in.options().dtype(out_dtype));
    return result;
  }
  // The ridge (see kRidge); an all-zero H (mean diagonal 0) gets the absolute 1e-12: minimise -g^T x alone is
  // unbounded for Bounds, and the ridge turns it into the minimum-norm-like regularised answer.
  auto mean_diag = torch::diagonal(H, 0, 1, 2).mean(1);
  auto ridge = kRidge * torch::where(mean_diag > 0, mean_diag, torch::ones_like(mean_diag));
  auto Hr = H.clone();
  torch::diagonal(Hr, 0, 1, 2).add_(ridge.unsqueeze(1));

  Outcome out;
  if (!simplex) {
    auto F0 = x0.defined() ? (x0 > 0) : torch::zeros({B, K}, torch::kBool);
    out = block_pivoting(Hr, ridge, g, F0, max_iterations, deadline);
    auto left = (~out.converged).nonzero().squeeze(1);
    if (left.numel() > 0) {
      auto sub = primal_active_set(Hr.index_select(0, left), ridge.index_select(0, left), g.index_select(0, left),
                                   out.x.index_select(0, left), false, max_iterations, deadline);
      out.converged.index_copy_(0, left, sub.converged);
      out.x.index_copy_(0, left, sub.x);
      out.iterations.index_copy_(0, left, out.iterations.index_select(0, left) + sub.iterations);
    }
  } else {
    auto start = x0.defined() ? simplex_start(x0) : torch::full({B, K}, 1.0 / static_cast<double>(K), H.options());
    out = primal_active_set(Hr, ridge, g, start, true, max_iterations, deadline);
  }
  result.iterations = out.iterations.max().item<int64_t>();
  result.converged = out.converged.all().item<bool>();
  result.kkt_residual = kkt_residuals(H, g, out.x, simplex).max().item<double>();
  result.x = out.x.to(out_dtype);
  return result;
}

}  // namespace den
