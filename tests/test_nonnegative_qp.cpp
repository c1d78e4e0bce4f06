// The batched non-negative QP solver (den/solve/nonnegative_qp.h) against brute force, at size, and at edges.
#include <gtest/gtest.h>

#include <den/solve/nonnegative_qp.h>

#include <chrono>
#include <iostream>
#include <limits>

namespace {

using den::NonnegativeQp;

// Brute force: the minimiser of a strictly convex QP over the feasible set is the minimiser of the face it lies
// on, so enumerate every free set F, solve the equality-constrained subproblem on it, keep the feasible
// candidates and take the one with the smallest objective. H [K, K], g [K], float64.
torch::Tensor brute_force(const torch::Tensor& H, const torch::Tensor& g, bool simplex) {
  const int64_t K = H.size(0);
  double best = std::numeric_limits<double>::infinity();
  torch::Tensor best_x;
  for (int64_t mask = simplex ? 1 : 0; mask < (int64_t{1} << K); ++mask) {
    std::vector<int64_t> free;
    for (int64_t i = 0; i < K; ++i)
      if (mask & (int64_t{1} << i)) free.push_back(i);
    auto x = torch::zeros({K}, torch::kFloat64);
    if (!free.empty()) {
      auto fi = torch::tensor(free, torch::kInt64);
      const int64_t n = fi.numel();
      auto Hff = H.index_select(0, fi).index_select(1, fi), gf = g.index_select(0, fi);
      torch::Tensor xf;
      if (simplex) {
        auto A = torch::zeros({n + 1, n + 1}, torch::kFloat64);
        A.slice(0, 0, n).slice(1, 0, n).copy_(Hff);
        A.slice(0, 0, n).select(1, n).fill_(1);
        A.select(0, n).slice(0, 0, n).fill_(1);
        auto r = torch::cat({gf, torch::ones({1}, torch::kFloat64)});
        xf = torch::linalg_solve(A, r).slice(0, 0, n);
      } else {
        xf = torch::linalg_solve(Hff, gf);
      }
      if (xf.min().item<double>() < -1e-13) continue;
      x.index_put_({fi}, xf.clamp_min(0));
    }
    double obj = (0.5 * x.dot(H.mv(x)) - g.dot(x)).item<double>();
    if (obj < best) best = obj, best_x = x;
  }
  return best_x;
}

// B random strictly convex problems of size K: H = A^T A + 0.1 I (A [K + 2, K]), g with mixed signs so that
// some bounds are active and some not.
std::pair<torch::Tensor, torch::Tensor> random_problems(int64_t B, int64_t K, uint64_t seed) {
  auto gen = at::detail::createCPUGenerator(seed);
  auto opt = torch::dtype(torch::kFloat64);
  auto A = torch::randn({B, K + 2, K}, gen, opt);
  auto H = torch::bmm(A.transpose(1, 2), A) + 0.1 * torch::eye(K, opt);
  auto g = torch::randn({B, K}, gen, opt) * 2 + 0.3;
  return {H, g};
}

void expect_matches_brute_force(NonnegativeQp kind) {
  const bool simplex = kind == NonnegativeQp::Simplex;
  for (int64_t K = 1; K <= 6; ++K) {
    auto [H, g] = random_problems(40, K, 100 + K);
    auto r = den::solve_nonnegative_qp(H, g, kind);
    ASSERT_EQ(r.x.sizes(), g.sizes());
    EXPECT_LT(r.kkt_residual, 1e-10) << "K " << K;
    EXPECT_GE(r.iterations, 1);
    int64_t n_active = 0;
    for (int64_t b = 0; b < H.size(0); ++b) {
      auto ref = brute_force(H[b], g[b], simplex);
      EXPECT_LT((r.x[b] - ref).abs().max().item<double>(), 1e-10) << "K " << K << " problem " << b;
      n_active += (ref == 0).sum().item<int64_t>();
    }
    // The problems exercise the constraints: some bounds are active (K = 1 Simplex trivially has none).
    if (K > 1) {
      EXPECT_GT(n_active, 0) << "K " << K;
    }
  }
}

// A K-variable non-negative least squares ||A x - b||^2 with x_true half zeros and noise, so that many bounds
// are active at the solution: H = A^T A, g = A^T b, one problem per "channel".
std::pair<torch::Tensor, torch::Tensor> nnls_problems(int64_t B, int64_t K, int64_t n, uint64_t seed) {
  auto gen = at::detail::createCPUGenerator(seed);
  auto opt = torch::dtype(torch::kFloat64);
  auto A = torch::randn({B, n, K}, gen, opt).abs() + 0.1 * torch::randn({B, n, K}, gen, opt);
  auto x_true = torch::randn({B, K, 1}, gen, opt).clamp_min(0);
  auto b = torch::bmm(A, x_true) + 0.5 * torch::randn({B, n, 1}, gen, opt);
  auto H = torch::bmm(A.transpose(1, 2), A);
  auto g = torch::bmm(A.transpose(1, 2), b).squeeze(2);
  return {H, g};
}

}  // namespace

TEST(NonnegativeQp, BoundsMatchesBruteForceOnSmallProblems) { expect_matches_brute_force(NonnegativeQp::Bounds); }

TEST(NonnegativeQp, SimplexMatchesBruteForceOnSmallProblems) { expect_matches_brute_force(NonnegativeQp::Simplex); }

TEST(NonnegativeQp, SimplexRowsSumToOneAndStayNonNegative) {
  auto [H, g] = random_problems(2000, 9, 7);
  auto r = den::solve_nonnegative_qp(H, g, NonnegativeQp::Simplex);
  EXPECT_LT((r.x.sum(1) - 1).abs().max().item<double>(), 1e-12);
  EXPECT_GE(r.x.min().item<double>(), 0.0);
  EXPECT_LT(r.kkt_residual, 1e-10);
}

TEST(NonnegativeQp, LargeBoundsProblemSatisfiesKkt) {
  // K = 800 (the size of an ACLS basis table), 2 problems; block pivoting changes many indices per iteration.
  // Measured: 7 iterations, 30% of the bounds active, KKT residual 4e-16 (the time is printed, not judged).
  auto [H, g] = nnls_problems(2, 800, 1200, 5);
  auto t0 = std::chrono::steady_clock::now();
  auto r = den::solve_nonnegative_qp(H, g, NonnegativeQp::Bounds);
  double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  auto active = (r.x == 0).to(torch::kFloat64).mean().item<double>();
  std::cout << "[ K = 800 Bounds ] " << secs << " s, " << r.iterations << " iterations, kkt " << r.kkt_residual
            << ", active fraction " << active << "\n";
  EXPECT_LT(r.kkt_residual, 1e-9);
  EXPECT_GT(active, 0.2);  // many bounds active: the problem is not an unconstrained solve in disguise
  EXPECT_LT(r.iterations, 50);
  EXPECT_GE(r.x.min().item<double>(), 0.0);
}

TEST(NonnegativeQp, TooSmallBudgetReturnsFeasibleIterateAndHonestResidual) {
  // Two iterations cannot solve a K = 120 problem (block pivoting needs ~6, then the active-set fallback runs
  // out too): x is still feasible and the residual says it is not the answer.
  auto [H, g] = nnls_problems(1, 120, 200, 4);
  auto full = den::solve_nonnegative_qp(H, g, NonnegativeQp::Bounds);
  auto cut = den::solve_nonnegative_qp(H, g, NonnegativeQp::Bounds, {}, 2);
  EXPECT_GE(cut.x.min().item<double>(), 0.0);
  EXPECT_GT(cut.kkt_residual, 1e-6);
  EXPECT_LT(full.kkt_residual, 1e-12);
  auto [Hs, gs] = random_problems(50, 8, 2);
  auto cs = den::solve_nonnegative_qp(Hs, gs, NonnegativeQp::Simplex, {}, 1);
  EXPECT_LT((cs.x.sum(1) - 1).abs().max().item<double>(), 1e-12);  // the primal iterate stays on the simplex
  EXPECT_GE(cs.x.min().item<double>(), 0.0);
}

TEST(NonnegativeQp, ATimeLimitEndsTheSolveWithAFeasibleIterateMarkedUnconverged) {
  // K = 800, 2 problems (7 iterations, above, each far longer than 1 ms): 1 ms ends it in its first iterations.
  auto [H, g] = nnls_problems(2, 800, 1200, 5);
  const auto full = den::solve_nonnegative_qp(H, g, NonnegativeQp::Bounds);
  auto t0 = std::chrono::steady_clock::now();
  const auto cut = den::solve_nonnegative_qp(H, g, NonnegativeQp::Bounds, {}, 0, 1e-3);
  const double cut_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_TRUE(full.converged);
  EXPECT_FALSE(cut.converged);
  EXPECT_GT(cut.kkt_residual, 1e-6);
  EXPECT_GE(cut.x.min().item<double>(), 0.0);
  EXPECT_TRUE(torch::isfinite(cut.x).all().item<bool>());
  // A limit the solve does not reach changes nothing.
  const auto roomy = den::solve_nonnegative_qp(H, g, NonnegativeQp::Bounds, {}, 0, 1000.0);
  EXPECT_TRUE(roomy.converged);
  EXPECT_TRUE(torch::equal(roomy.x, full.x));
  std::cout << "[ K = 800 Bounds, 1 ms ] " << cut_s << " s, kkt " << cut.kkt_residual << "\n";
  // Simplex: the last primal iterate, on the simplex.
  auto [Hs, gs] = random_problems(50, 8, 2);
  const auto cs = den::solve_nonnegative_qp(Hs, gs, NonnegativeQp::Simplex, {}, 0, 1e-9);
  EXPECT_FALSE(cs.converged);
  EXPECT_LT((cs.x.sum(1) - 1).abs().max().item<double>(), 1e-12);
  EXPECT_GE(cs.x.min().item<double>(), 0.0);
  EXPECT_TRUE(den::solve_nonnegative_qp(Hs, gs, NonnegativeQp::Simplex).converged);
  // Out of iterations is unconverged too.
  EXPECT_FALSE(den::solve_nonnegative_qp(H, g, NonnegativeQp::Bounds, {}, 1).converged);
}

TEST(NonnegativeQp, SingularHessianHasFiniteMinimiser) {
  // Variable 2 has no data (zero row and column, g_2 = 0) and variables 0, 1 are collinear (H rank 1 on
  // them): the ridge makes the minimiser unique and finite, the unobserved variable stays 0.
  auto a = torch::tensor({1.0, 2.0, 0.0}, torch::kFloat64);
  auto H = torch::outer(a, a).unsqueeze(0);
  auto g = (a * 3.0).unsqueeze(0);  // A x = b with b = 3: any x0 + 2 x1 = 3, x >= 0, is optimal
  auto r = den::solve_nonnegative_qp(H, g, NonnegativeQp::Bounds);
  EXPECT_TRUE(torch::isfinite(r.x).all().item<bool>());
  EXPECT_NEAR((r.x[0][0] + 2 * r.x[0][1]).item<double>(), 3.0, 1e-9);
  EXPECT_EQ(r.x[0][2].item<double>(), 0.0);
  EXPECT_LT(r.kkt_residual, 1e-9);
  auto s = den::solve_nonnegative_qp(H, g, NonnegativeQp::Simplex);
  EXPECT_NEAR(s.x.sum().item<double>(), 1.0, 1e-12);
  EXPECT_LT(s.kkt_residual, 1e-9);
  // All-zero problem: x = 0 for Bounds, any simplex point for Simplex (residual 0 either way).
  auto z = den::solve_nonnegative_qp(torch::zeros({1, 3, 3}, torch::kFloat64), torch::zeros({1, 3}, torch::kFloat64),
                                     NonnegativeQp::Bounds);
  EXPECT_EQ(z.x.abs().max().item<double>(), 0.0);
}

TEST(NonnegativeQp, WarmStartGivesTheSameAnswer) {
  auto [H, g] = nnls_problems(3, 120, 200, 9);
  auto cold = den::solve_nonnegative_qp(H, g, NonnegativeQp::Bounds);
  auto gen = at::detail::createCPUGenerator(1);
  // Near the answer (the alternation's case) and an arbitrary infeasible start.
  auto near = cold.x + 0.01 * torch::randn(cold.x.sizes(), gen, torch::dtype(torch::kFloat64));
  for (const auto& x0 : {near, torch::randn(cold.x.sizes(), gen, torch::dtype(torch::kFloat64))}) {
    auto warm = den::solve_nonnegative_qp(H, g, NonnegativeQp::Bounds, x0);
    EXPECT_LT((warm.x - cold.x).abs().max().item<double>(), 1e-9 * cold.x.abs().max().item<double>());
  }
  auto [Hs, gs] = random_problems(200, 5, 3);
  auto cs = den::solve_nonnegative_qp(Hs, gs, NonnegativeQp::Simplex);
  auto ws = den::solve_nonnegative_qp(Hs, gs, NonnegativeQp::Simplex, torch::rand({200, 5}, gen, torch::kFloat64));
  EXPECT_LT((ws.x - cs.x).abs().max().item<double>(), 1e-10);
  // Warm start from the answer itself: one iteration confirms it.
  auto again = den::solve_nonnegative_qp(H, g, NonnegativeQp::Bounds, cold.x);
  EXPECT_EQ(again.iterations, 1);
}

TEST(NonnegativeQp, SingleVariableSimplexIsOne) {
  auto H = torch::tensor({2.0, 0.0, 5.0}, torch::kFloat64).view({3, 1, 1});
  auto g = torch::tensor({-4.0, 1.0, 100.0}, torch::kFloat64).view({3, 1});
  auto r = den::solve_nonnegative_qp(H, g, NonnegativeQp::Simplex);
  EXPECT_TRUE(torch::allclose(r.x, torch::ones({3, 1}, torch::kFloat64), 0, 1e-15));
  // Bounds for comparison: max(g / H, 0), with the zero-curvature, positive-g problem regularised by the ridge.
  auto b = den::solve_nonnegative_qp(H.slice(0, 0, 1), g.slice(0, 0, 1), NonnegativeQp::Bounds);
  EXPECT_EQ(b.x.item<double>(), 0.0);
}

TEST(NonnegativeQp, FloatInputReturnsFloat) {
  auto [H, g] = random_problems(10, 4, 11);
  auto r = den::solve_nonnegative_qp(H.to(torch::kFloat32), g.to(torch::kFloat32), NonnegativeQp::Bounds);
  EXPECT_EQ(r.x.scalar_type(), torch::kFloat32);
  auto d = den::solve_nonnegative_qp(H, g, NonnegativeQp::Bounds);
  EXPECT_LT((r.x.to(torch::kFloat64) - d.x).abs().max().item<double>(), 1e-4);
}

TEST(NonnegativeQp, BadInputIsRejectedWithTheArgumentName) {
  auto [H, g] = random_problems(2, 3, 1);
  auto expect_error = [](auto&& f, const std::string& needle) {
    try {
      f();
      ADD_FAILURE() << "no error, expected one mentioning " << needle;
    } catch (const c10::Error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  auto Hn = H.clone();
  Hn[0][1][1] = std::numeric_limits<double>::quiet_NaN();
  expect_error([&] { den::solve_nonnegative_qp(Hn, g, NonnegativeQp::Bounds); }, "H");
  auto gi = g.clone();
  gi[1][0] = std::numeric_limits<double>::infinity();
  expect_error([&] { den::solve_nonnegative_qp(H, gi, NonnegativeQp::Bounds); }, "g");
  expect_error([&] { den::solve_nonnegative_qp(H, g.slice(1, 0, 2), NonnegativeQp::Bounds); }, "[B, K]");
  expect_error([&] { den::solve_nonnegative_qp(H.slice(2, 0, 2), g, NonnegativeQp::Bounds); }, "[B, K, K]");
  expect_error([&] { den::solve_nonnegative_qp(H, g, NonnegativeQp::Simplex, torch::zeros({2, 4}, torch::kFloat64)); },
               "x0");
  auto xn = torch::zeros({2, 3}, torch::kFloat64);
  xn[0][0] = std::numeric_limits<double>::quiet_NaN();
  expect_error([&] { den::solve_nonnegative_qp(H, g, NonnegativeQp::Simplex, xn); }, "x0");
}
