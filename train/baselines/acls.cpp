// ACLS baseline (Alldrin et al. 2008 style, docs/design.md 7): bivariate tabulated bases, alternating exact NNLS.
#include <den/train/baselines/acls.h>
#include <den/util/tensor_options.h>

#include <den/solve/nonnegative_qp.h>
#include <den/util/checks.h>
#include <den/train/init.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>

namespace den {
namespace {


// The training (or rendering) data in float64.
struct AclsData {
  torch::Tensor Y;  // [n_p, m, C] target, zero where masked
  torch::Tensor R;  // [n_p, m, C] radiance L (i.n) M: the factor from reflectance to pixel
  torch::Tensor M;  // [n_p, m] bool
  BivariateLookup lookup;
};

AclsData make_data(const PreparedObservations& obs, int64_t n_h, int64_t n_d) {
  AclsData d;
  d.M = obs.mask;
  d.Y = obs.target.to(torch::kFloat64).contiguous();
  d.R = obs.radiance.to(torch::kFloat64).contiguous();
  d.lookup = grid_lookup(obs.cosines.to(torch::kFloat64), n_h, n_d);
  return d;
}

// Rendered pixels [n_p, m, C] of weights w [n_p, n_c] and tables.
torch::Tensor render_data(const AclsData& d, const torch::Tensor& w, const torch::Tensor& tables) {
  return render_bivariate(d.lookup, d.R, w, tables);
}

// Training MSE: squared error over valid values / (valid observations x C), over every rank's points.
double acls_training_mse(const AclsData& d, const torch::Tensor& w, const torch::Tensor& tables, const Communicator& comm) {
  double n_values = static_cast<double>(d.M.sum().item<int64_t>() * d.Y.size(2));
  double sse = n_values > 0 ? (render_data(d, w, tables) - d.Y).pow(2).sum().item<double>() : 0.0;
  if (comm.distributed()) {
    auto sums = torch::tensor({sse, n_values}, kF64);
    comm.sum(sums);
    sse = sums[0].item<double>();
    n_values = sums[1].item<double>();
  }
  if (n_values == 0) return 0.0;
  return sse / n_values;
}


// w step: per point, min over w >= 0 of sum_{j, k} (y_jk - R_jk sum_c w_c f_ck(j))^2. w0 warm-starts. When the
// budget ends it, the points it reached are solved and the others keep w0 (*complete says which happened).
torch::Tensor weight_step(const AclsData& d, const torch::Tensor& tables, const torch::Tensor& w0, const Budget& budget,
                          bool* complete) {
  const int64_t n_p = d.Y.size(0), n_c = tables.size(0);
  auto H = torch::zeros({n_p, n_c, n_c}, kF64);
  auto g = torch::zeros({n_p, n_c}, kF64);
  *complete = true;
  for (auto [p0, p1] : point_chunks(n_p, d.Y.size(1))) {
    if (p0 > 0 && budget.spent()) {
      *complete = false;
      auto w = w0.clone();
      w.narrow(0, 0, p0).copy_(solve_nonnegative_qp(H.narrow(0, 0, p0), g.narrow(0, 0, p0), NonnegativeQp::Bounds,
                                                    w0.narrow(0, 0, p0)).x);
      return w;
    }
    auto A = basis_values(tables, d.lookup, p0, p1) * d.R.narrow(0, p0, p1 - p0).unsqueeze(-1);  // [np,m,C,n_c]
    auto Af = A.reshape({p1 - p0, -1, n_c});
    H.narrow(0, p0, p1 - p0).copy_(torch::bmm(Af.transpose(1, 2), Af));
    g.narrow(0, p0, p1 - p0).copy_(torch::bmm(Af.transpose(1, 2), d.Y.narrow(0, p0, p1 - p0).reshape({p1 - p0, -1, 1})).squeeze(2));
  }
  return solve_nonnegative_qp(H, g, NonnegativeQp::Bounds, w0).x;
}

// The first-difference smoothness matrix of one channel's unknowns (n_c tables of n_h x n_d, flattened as
// c * n_h n_d + a n_d + b): sum over neighbouring cells (i, j) of (f_i - f_j)^2 = f^T S f. [K, K] float64.
torch::Tensor smoothness_matrix(int64_t n_c, int64_t n_h, int64_t n_d) {
  const int64_t cells = n_h * n_d, K = n_c * cells;
  std::vector<int64_t> from, to;
  for (int64_t c = 0; c < n_c; ++c)
    for (int64_t a = 0; a < n_h; ++a)
      for (int64_t b = 0; b < n_d; ++b) {
        const int64_t i = c * cells + a * n_d + b;
        if (a + 1 < n_h) from.push_back(i), to.push_back(i + n_d);
        if (b + 1 < n_d) from.push_back(i), to.push_back(i + 1);
      }
  auto fi = torch::tensor(from, torch::kInt64), ti = torch::tensor(to, torch::kInt64);
  auto S = torch::zeros({K * K}, kF64);
  auto ones = torch::ones({fi.numel()}, kF64);
  S.index_add_(0, fi * K + fi, ones).index_add_(0, ti * K + ti, ones);
  S.index_add_(0, fi * K + ti, -ones).index_add_(0, ti * K + fi, -ones);
  return S.view({K, K});
}

// Table step: per channel k, min over f >= 0 of sum_obs (y_k - R_k sum_c w_c sum_q beta_q f_ck[cell_q])^2
// + lambda_k f^T S f. The normal equations are accumulated per chunk of valid observations: each observation's
// row of the design matrix has 4 n_c non-zeros u = w_c beta_q at columns c * cells + cell_q, so it adds
// R_k^2 u u^T to H_k and R_k y_k u to g_k (index_add of the small outer products; duplicate columns, where a
// lookup sits on the table's edge, add up as they should).
// The chunks are summed in a random order until `budget` has `reserve` seconds left (at least one chunk): the
// least squares over a random subset of the points when time runs short.
// In a data-parallel fit every rank sums all of its chunks and the normal equations are summed over the ranks.
// The solve (the non-negative least squares after the sums) ends where `budget` has `solve_reserve` seconds
// left; *converged says whether it finished, *solve_s the seconds it took.
torch::Tensor table_step(const AclsData& d, const torch::Tensor& w, const torch::Tensor& tables0,
                         const torch::Tensor& S, double smoothness, const Budget& budget, double reserve,
                         double solve_reserve, at::Generator& gen, const Communicator& comm, double* solve_s,
                         bool* converged) {
  const int64_t n_c = tables0.size(0), C = tables0.size(1), n_h = tables0.size(2), n_d = tables0.size(3);
  const int64_t cells = n_h * n_d, K = n_c * cells, Q = 4 * n_c;
  auto H = torch::zeros({C, K * K}, kF64);
  auto g = torch::zeros({C, K}, kF64);
  const int64_t m = d.Y.size(1);
  auto col_offset = (torch::arange(n_c, torch::kInt64) * cells).view({1, n_c, 1});
  const auto all = point_chunks(d.Y.size(0), m);
  const auto order = torch::randperm(static_cast<int64_t>(all.size()), gen, torch::kInt64);
  for (int64_t k = 0; k < order.size(0); ++k) {
    if (k > 0 && !comm.distributed() && budget.spent(reserve)) break;
    const auto [p0, p1] = all[order[k].item<int64_t>()];
    const int64_t np = p1 - p0;
    auto valid = d.M.narrow(0, p0, np).reshape({-1}).nonzero().squeeze(1);
    if (valid.numel() == 0) continue;
    auto point = valid.div(m, "floor") + p0;                                              // [N]
    auto cell = d.lookup.cell.narrow(0, p0, np).reshape({-1, 4}).index_select(0, valid);  // [N, 4]
    auto beta = d.lookup.weight.narrow(0, p0, np).reshape({-1, 4}).index_select(0, valid);
    auto r = d.R.narrow(0, p0, np).reshape({-1, C}).index_select(0, valid);  // [N, C]
    auto y = d.Y.narrow(0, p0, np).reshape({-1, C}).index_select(0, valid);
    auto u = (w.index_select(0, point).unsqueeze(2) * beta.unsqueeze(1)).reshape({-1, Q});  // [N, Q]
    auto col = (cell.unsqueeze(1) + col_offset).reshape({-1, Q});                            // [N, Q]
    auto flat = (col.unsqueeze(2) * K + col.unsqueeze(1)).reshape({-1});                     // [N Q Q]
    auto outer = (u.unsqueeze(2) * u.unsqueeze(1)).reshape({1, -1, Q * Q});                  // [1, N, QQ]
    // One 1-D index_add_ per channel into that channel's contiguous row: faster than bincount or an index_add_
    // along dim 1 of [C, K K].
    auto cols = col.reshape({-1});
    for (int64_t k = 0; k < C; ++k) {
      auto rk = r.select(1, k);
      H[k].index_add_(0, flat, (outer * (rk * rk).view({1, -1, 1})).reshape({-1}));
      g[k].index_add_(0, cols, (u * (rk * y.select(1, k)).unsqueeze(1)).reshape({-1}));
    }
  }
  comm.sum(H);
  comm.sum(g);
  const auto solve_start = std::chrono::steady_clock::now();
  auto Hk = H.view({C, K, K});
  // The smoothness weight, relative to the data's mean curvature per unknown so that it is unit-free (and
  // invariant to the w-f scale). A channel without data (mean diagonal 0) gets the plain weight.
  auto mean_diag = torch::diagonal(Hk, 0, 1, 2).mean(1);
  auto lambda = smoothness * torch::where(mean_diag > 0, mean_diag, torch::ones_like(mean_diag));
  Hk = Hk + lambda.view({C, 1, 1}) * S.unsqueeze(0);
  const double max_s = budget.time_limit(solve_reserve);
  const auto qp = solve_nonnegative_qp(Hk, g, NonnegativeQp::Bounds, tables0.permute({1, 0, 2, 3}).reshape({C, K}),
                                       0, max_s);
  const auto& x = qp.x;
  *converged = qp.converged;
  *solve_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - solve_start).count();
  return x.view({C, n_c, n_h, n_d}).permute({1, 0, 2, 3}).contiguous();
}

// Seconds of a training_mse pass, from the time of rendering its first chunk (with a margin of a fifth).
double estimated_pass_seconds(const AclsData& d, const torch::Tensor& w, const torch::Tensor& tables) {
  const auto chunks = point_chunks(d.Y.size(0), d.Y.size(1));
  if (chunks.empty()) return 0.0;
  const auto [p0, p1] = chunks.front();
  const auto start = std::chrono::steady_clock::now();
  auto f = basis_values(tables, d.lookup, p0, p1);
  auto rho = (f * w.narrow(0, p0, p1 - p0).view({p1 - p0, 1, 1, -1})).sum(-1);
  (void)(rho * d.R.narrow(0, p0, p1 - p0) - d.Y.narrow(0, p0, p1 - p0)).pow(2).sum().item<double>();
  const double one = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return 1.2 * one * static_cast<double>(chunks.size());
}

// The w-f scale: each basis's weights rescaled to mean 1 over the points and its tables by the inverse, so the
// product (the fit) is unchanged and neither drifts towards 0 or infinity over the alternation. An unused basis
// (all weights 0) is left as it is.
void normalise(torch::Tensor& w, torch::Tensor& tables, const Communicator& comm) {
  torch::Tensor s;  // [n_c]: the mean weight of each basis over every rank's points
  if (comm.distributed()) {
    auto sums = torch::cat({w.sum(0), torch::full({1}, static_cast<double>(w.size(0)), kF64)});
    comm.sum(sums);
    s = sums.narrow(0, 0, w.size(1)) / sums[w.size(1)];
  } else {
    s = w.mean(0);
  }
  auto scale = torch::where(s > 0, s, torch::ones_like(s));
  w = w / scale;
  tables = tables * scale.view({-1, 1, 1, 1});
}

void check_acls_options(const BaselineOptions& options, const AclsOptions& acls) {
  TORCH_CHECK(options.n_c() >= 1, "fit_acls: options.n_c (bases) must be >= 1, got ", options.n_c());
  check_table_size(acls.n_theta_h(), "fit_acls: acls.n_theta_h");
  check_table_size(acls.n_theta_d(), "fit_acls: acls.n_theta_d");
  TORCH_CHECK(acls.smoothness() >= 0 && std::isfinite(acls.smoothness()),
              "fit_acls: acls.smoothness must be finite and >= 0, got ", acls.smoothness());
}

// The alternation's state: the weights w [n_p, n_c], the tables [n_c, C, n_h, n_d], the last table solve's
// seconds (over every rank) and whether it converged.
struct AclsState {
  torch::Tensor w, tables;
  double solve_s = 0;
  bool converged = true;
};

// The start: w one-hot in the k-means labels, then a first table step from all-ones tables.
AclsState start_state(const AclsData& d, const torch::Tensor& labels, const torch::Tensor& S, int64_t n_c,
                      const AclsOptions& acls, const Budget& step_budget, at::Generator& gen,
                      const Communicator& comm) {
  const int64_t C = d.Y.size(2);
  AclsState st;
  st.w = torch::one_hot(labels.to(torch::kInt64), n_c).to(torch::kFloat64);
  // All cells free as the first table step's warm start (the solver reads only x0 > 0 from it): most entries
  // of a fitted table are positive, so block pivoting starts near the answer (from all-fixed it needed 78
  // iterations on the co-located test capture, from all-free a handful).
  st.tables = torch::ones({n_c, C, acls.n_theta_h(), acls.n_theta_d()}, kF64);
  normalise(st.w, st.tables, comm);
  // The first table step leaves time for the loss after it: a pass estimated from one chunk's rendering. Its
  // sums also leave the solve such a pass, as no solve has been timed yet (leaving none, a short budget cut the
  // solve after its first iterations). A first solve the budget cut short is still taken: the tables it starts
  // from are a placeholder, not a fit.
  const double first_pass_s = comm.max(estimated_pass_seconds(d, st.w, st.tables));
  st.tables = table_step(d, st.w, st.tables, S, acls.smoothness(), step_budget, 2 * first_pass_s, first_pass_s, gen,
                         comm, &st.solve_s, &st.converged);
  st.solve_s = comm.max(st.solve_s);
  return st;
}

// One alternation: the w step, then the table step. False when the budget cut it short (`spent`, with the
// seconds to leave): the points solved so far keep their new w, and the tables stay as they were.
bool alternate(AclsState& st, const AclsData& d, const torch::Tensor& S, const AclsOptions& acls,
               const Budget& step_budget, double loss_pass_s, const std::function<bool(double)>& spent,
               at::Generator& gen, const Communicator& comm) {
  bool complete = true;
  st.w = weight_step(d, st.tables, st.w, step_budget, &complete);
  // What a table step leaves after its sums: its solve (the last one's time, with a margin of a fifth) and the
  // loss after it. The solves' times vary from step to step by several times, so the solve is also cut where
  // only the loss pass is left, and a cut solve keeps the tables it started from.
  const double table_reserve = loss_pass_s + 1.2 * st.solve_s;
  if (!complete || spent(table_reserve)) return false;
  normalise(st.w, st.tables, comm);
  double step_solve_s = 0;
  auto next = table_step(d, st.w, st.tables, S, acls.smoothness(), step_budget, table_reserve, loss_pass_s, gen, comm,
                         &step_solve_s, &st.converged);
  st.solve_s = comm.max(step_solve_s);
  // The budget ended the solve: its iterate may fit worse than the tables.
  if (!st.converged && spent(loss_pass_s)) return false;
  st.tables = std::move(next);
  return true;
}

}  // namespace

std::unique_ptr<FittedSvbrdf> fit_acls(const PreparedObservations& train, const BaselineOptions& options,
                                       const AclsOptions& acls) {
  const Budget budget(options.seconds());
  auto elapsed = [&] { return budget.elapsed(); };
  check_acls_options(options, acls);
  torch::NoGradGuard no_grad;
  const int64_t n_c = options.n_c(), n_p = train.n_p();
  const int64_t n_h = acls.n_theta_h(), n_d = acls.n_theta_d();

  // The k-means start shared with DEN and DSC: a low quantile of each point's reflectance, k-means++ on it.
  auto init = kmeans_start(train, options);
  AclsData d = make_data(train, n_h, n_d);
  auto S = smoothness_matrix(n_c, n_h, n_d);
  // A data-parallel fit: the ranks take every decision together (the slowest rank's clock, any rank's stop
  // request), and their w and table steps run whole (a step cut by the budget on one rank only would leave the
  // ranks with different tables).
  const auto& comm = options.parallel().communicator;
  const bool parallel = comm.distributed();
  const Budget unlimited(0.0);
  const Budget& step_budget = parallel ? unlimited : budget;
  const std::function<bool(double)> spent = [&](double reserve) {
    return parallel ? comm.max(budget.spent(reserve) ? 1.0 : 0.0) > 0 : budget.spent(reserve);
  };
  auto agreed_elapsed = [&] { return comm.max(elapsed()); };

  auto gen = at::detail::createCPUGenerator(options.seed());
  AclsState st = start_state(d, init.labels, S, n_c, acls, step_budget, gen, comm);
  torch::Tensor& w = st.w;
  torch::Tensor& tables = st.tables;

  const double loss_start = agreed_elapsed();
  std::vector<TracePoint> trace{{elapsed(), acls_training_mse(d, w, tables, comm)}};
  const double loss_pass_s = 1.2 * (agreed_elapsed() - loss_start);  // what a table step leaves for the loss after it
  if (options.on_iteration()) options.on_iteration()(trace.back());
  std::string stop_reason = "converged";
  int64_t iterations = 0;
  while (true) {
    const char* why = budget_spent(options, iterations, agreed_elapsed());
    // Iterations and the agreed clock give every rank the same answer; a stop request is any rank's.
    if (parallel && comm.max(stop_requested() ? 1.0 : 0.0) > 0) why = "stop request";
    if (why) {
      stop_reason = why;
      break;
    }
    const bool whole = alternate(st, d, S, acls, step_budget, loss_pass_s, spent, gen, comm);
    ++iterations;
    if (!whole) {
      stop_reason = "seconds";
      break;
    }
    const double previous = trace.back().mse;
    trace.push_back({elapsed(), acls_training_mse(d, w, tables, comm)});
    if (options.on_iteration()) options.on_iteration()(trace.back());
    if (spent(0.0)) {  // (a table step the budget cut short says nothing about convergence)
      stop_reason = "seconds";
      break;
    }
    // Relative change of the training loss; a loss of exactly 0 has converged (1e-300 avoids 0 / 0).
    if (std::abs(previous - trace.back().mse) <= options.tolerance() * std::max(previous, 1e-300)) break;
  }
  TORCH_CHECK(w.size(0) == n_p, "fit_acls: internal error, weights lost points");
  w = comm.all_gather_rows(w.contiguous());  // every rank's points' weights, in rank order
  auto fitted = make_acls_fit(w.contiguous(), tables.contiguous());
  fitted->trace = std::move(trace);
  fitted->stop_reason = stop_reason;
  fitted->iterations = iterations;
  return fitted;
}

}  // namespace den
