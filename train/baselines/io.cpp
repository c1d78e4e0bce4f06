#include <den/train/baselines/io.h>

#include <den/modules/basis_normal_equations.h>
#include <den/modules/reprojection_loss.h>
#include <den/modules/table_normal_equations.h>
#include <den/solve/nonnegative_qp.h>
#include <den/train/init.h>
#include <den/train/tabulated_fit.h>

#include <chrono>
#include <functional>

namespace den {
namespace {
constexpr int64_t kChunk = 1024;  // points per chunk: where the budget can end a z step or a table step's sums

struct IoProblem {
  PreparedObservations prep;  // float64
  BrdfOptions brdf;           // the options prep was made with: every model of the alternation has them
  torch::Tensor f0;           // [n_c]
  int64_t n_s = 0, n_c = 0, C = 0;
  double n_values = 1;        // the MSE's denominator (over every rank's points)
  Communicator comm;          // a data-parallel fit's ranks (one process: every sum is its own)

  TabulatedSvbrdf model(const torch::Tensor& B) const { return TabulatedSvbrdf(B, f0, brdf, "io: B"); }
};

std::vector<torch::Tensor> chunks(int64_t n_p) {
  std::vector<torch::Tensor> out;
  for (int64_t s = 0; s < n_p; s += kChunk) out.push_back(torch::arange(s, std::min(n_p, s + kChunk), torch::kInt64));
  return out;
}



/// Training MSE of (B, z), over every rank's points: RP fused with the squared error (one evaluation of the
/// bases per observation, no rendering formed).
double loss_of(const IoProblem& pb, const torch::Tensor& B, const torch::Tensor& z) {
  const double sse = reprojection_squared_error(z, pb.model(B), pb.prep).sse.item<double>();
  return pb.comm.sum(sse) / pb.n_values;
}

struct ZStep {
  torch::Tensor z;
  double mse = 0;         ///< valid only when complete
  bool complete = true;   ///< false: the budget ended it; the points not reached keep z_prev
};

/// The z step: per point min ||R z - I||^2 over the simplex, R [m C, n_c] the bases' renderings. Returns z and
/// the MSE it reaches (from the normal equations: ||R z - I||^2 = z^T H z - 2 g^T z + I^T I, no extra pass).
ZStep z_step(const IoProblem& pb, const torch::Tensor& B, const torch::Tensor& z_prev, const Budget& budget) {
  const auto model = pb.model(B);
  std::vector<torch::Tensor> parts;
  double sse = 0;
  for (const auto& idx : chunks(pb.prep.n_p())) {
    if (!parts.empty() && budget.spent()) {  // each point's solve is its own: the rest keep their z
      const int64_t done = idx[0].item<int64_t>();
      parts.push_back(z_prev.narrow(0, done, pb.prep.n_p() - done));
      return {torch::cat(parts), 0.0, false};
    }
    // H = R R^T, g = R I, c = I.I per point (R the bases' renderings, zero where masked): the layers' kernel
    const auto ne = basis_normal_equations(model, pb.prep.select(idx)).all;
    auto z = solve_nonnegative_qp(ne.H, ne.g, NonnegativeQp::Simplex, z_prev.index_select(0, idx)).x;
    auto zHz = torch::einsum("pc,pcd,pd->p", {z, ne.H, z});
    sse += (zHz - 2 * (ne.g * z).sum(1) + ne.c).sum().item<double>();
    parts.push_back(z);
  }
  return {parts.empty() ? z_prev : torch::cat(parts), std::max(0.0, pb.comm.sum(sse)) / pb.n_values, true};
}

/// The table step's least squares, solved exactly: with z fixed and S, F held at B's, I^ is linear in the
/// entries of B* (each observation reads two NDF samples and k_d of every basis). Returns the minimiser. The
/// normal equations are summed over chunks of points in a random order until `budget` has `reserve` seconds
/// left (at least one chunk): a least squares over a random subset of the points when time runs short. The solve
/// ends where `solve_reserve` is left (the loss pass after it); undefined: the budget ended it. *solve_s: the
/// seconds it took.
torch::Tensor table_solution(const IoProblem& pb, const torch::Tensor& B, const torch::Tensor& z, double smoothness,
                             const Budget& budget, double reserve, double solve_reserve, at::Generator& gen,
                             double* solve_s) {
  const int64_t n_s = pb.n_s, n_c = pb.n_c, C = pb.C, K3 = 3 * n_c, K = (n_s + 1) * n_c;
  const auto model = pb.model(B);  // S and F held at B's
  // Normal equations grouped by NDF bin: the observations of bin b read the same 3 n_c entries (the layers'
  // kernel, modules/table_normal_equations.h).
  auto Hb = torch::zeros({n_s, C, K3, K3}, torch::kFloat64);
  auto gb = torch::zeros({n_s, C, K3}, torch::kFloat64);
  const int64_t n_p = pb.prep.n_p(), n_chunks = (n_p + kChunk - 1) / kChunk;
  const auto order = torch::randperm(n_chunks, gen, torch::kInt64);
  for (int64_t k = 0; k < n_chunks; ++k) {
    if (k > 0 && !pb.comm.distributed() && budget.spent(reserve)) break;  // the ranks sum all their chunks
    const int64_t first = order[k].item<int64_t>() * kChunk;
    add_table_normal_equations(model, pb.prep, z, first, std::min(n_p, first + kChunk), Hb, gb);
  }
  pb.comm.sum(Hb);  // every rank's observations
  pb.comm.sum(gb);
  auto H = torch::zeros({C, K, K}, torch::kFloat64);
  auto g = torch::zeros({C, K}, torch::kFloat64);
  auto pos = torch::empty({K3}, torch::kInt64);
  const auto channel = torch::arange(C, torch::kInt64);
  auto p = pos.accessor<int64_t, 1>();
  for (int64_t b = 0; b < n_s; ++b) {
    for (int64_t c = 0; c < n_c; ++c) {
      p[3 * c + 0] = c * (n_s + 1) + b;
      p[3 * c + 1] = c * (n_s + 1) + std::min(b + 1, n_s - 1);  // past the last sample the weight is 0
      p[3 * c + 2] = c * (n_s + 1) + n_s;                       // k_d
    }
    // Accumulating: past the last sample two entries of a row share a position.
    c10::List<c10::optional<torch::Tensor>> h_index, g_index;
    h_index.push_back(channel.view({-1, 1, 1}));
    h_index.push_back(pos.view({1, -1, 1}));
    h_index.push_back(pos.view({1, 1, -1}));
    g_index.push_back(channel.view({-1, 1}));
    g_index.push_back(pos.view({1, -1}));
    H.index_put_(h_index, Hb[b], true);
    g.index_put_(g_index, gb[b], true);
  }
  // A proximal term towards the current tables, 1e-9 of the mean diagonal: entries no observation reads
  // (NDF bins beyond every measured theta_h) keep their value instead of leaving H singular; for observed
  // entries the pull is far below the data's.
  // Smoothness: lambda (relative to the mean diagonal) times the squared second difference of every NDF table
  // along u. A bin that only a few training observations reach is otherwise free to fit their noise with a
  // spike that new lights then see. Measured (20 alternations, built-in capture): held-out PSNR 11.4 dB without
  // it, 44.1 dB at 1e-4; on the ball crop 44.0 against 45.2 dB held out (training 49.2 against 47.5 dB).
  if (smoothness > 0) {
    auto L = torch::zeros({n_s - 2, n_s}, torch::kFloat64);
    for (int64_t k = 0; k + 2 < n_s; ++k) {
      L[k][k] = 1.0;
      L[k][k + 1] = -2.0;
      L[k][k + 2] = 1.0;
    }
    auto LtL = L.t().mm(L);
    auto scale = H.diagonal(0, 1, 2).mean(1) * smoothness;  // [C]
    for (int64_t c = 0; c < n_c; ++c) {
      auto block = H.narrow(1, c * (n_s + 1), n_s).narrow(2, c * (n_s + 1), n_s);
      block += scale.view({C, 1, 1}) * LtL;
    }
  }
  auto x0 = B.permute({2, 1, 0}).reshape({C, K});
  auto mu = (H.diagonal(0, 1, 2).mean(1) * 1e-9).clamp_min(1e-30).view({C, 1});
  H += torch::diag_embed(mu.expand({C, K}));
  g += mu * x0;
  const double max_s = budget.time_limit(solve_reserve);
  const auto solve_start = std::chrono::steady_clock::now();
  const auto qp = solve_nonnegative_qp(H, g, NonnegativeQp::Bounds, x0, 0, max_s);
  *solve_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - solve_start).count();
  if (!qp.converged && budget.seconds() > 0 && budget.spent(solve_reserve)) return {};
  return qp.x.view({C, n_c, n_s + 1}).permute({2, 1, 0}).contiguous();
}
}  // namespace

namespace {
/// The alternation on float64 prepared observations, within `budget` (started by the caller).
std::unique_ptr<FittedSvbrdf> run_io(PreparedObservations prep, const torch::Tensor& B0, const torch::Tensor& z0,
                                     const BaselineOptions& o, const IoOptions& io, const Budget& budget);
}  // namespace

std::unique_ptr<FittedSvbrdf> fit_io(const PreparedObservations& train, const BaselineOptions& o,
                                     const IoOptions& io) {
  TORCH_CHECK(o.n_c() >= 1, "fit_io: n_c must be >= 1, got ", o.n_c());
  torch::NoGradGuard no_grad;
  const Budget budget(o.seconds());
  auto prep = train.to(torch::kFloat64);
  // The same start as DEN: k-means clusters of the diffuse colour, each with its initial table.
  auto init = kmeans_start(prep, o);
  auto z = torch::one_hot(init.labels.clamp_min(0), o.n_c()).to(torch::kFloat64);
  return run_io(std::move(prep), init.B, z, o, io, budget);
}

std::unique_ptr<FittedSvbrdf> fit_io_from(const PreparedObservations& train, const torch::Tensor& B0,
                                          const torch::Tensor& z0, const BaselineOptions& o, const IoOptions& io) {
  torch::NoGradGuard no_grad;
  const Budget budget(o.seconds());
  return run_io(train.to(torch::kFloat64), B0, z0, o, io, budget);
}

namespace {
/// The problem of the alternation from float64 prepared observations and the start (B0, z0), checked with the
/// options.
IoProblem make_problem(PreparedObservations prep, const torch::Tensor& B0, const torch::Tensor& z0,
                       const BaselineOptions& o, const IoOptions& io) {
  TORCH_CHECK(io.smoothness() >= 0, "fit_io: smoothness must be >= 0, got ", io.smoothness());
  TORCH_CHECK(io.update_z() || io.update_tables(), "fit_io: update_z and update_tables are both false: nothing to fit");
  IoProblem pb;
  pb.prep = std::move(prep);
  pb.brdf = pb.prep.terms.options;
  pb.n_s = pb.brdf.n_s();
  pb.n_c = B0.size(1);
  pb.C = pb.prep.channels();
  TORCH_CHECK(B0.dim() == 3 && B0.size(0) == pb.n_s + 1 && B0.size(2) == pb.C, "fit_io: B0 has shape ",
              B0.sizes(), "; expected [n_s + 1, n_c, C] = [", pb.n_s + 1, ", n_c, ", pb.C, "]");
  TORCH_CHECK(z0.dim() == 2 && z0.size(0) == pb.prep.n_p() && z0.size(1) == pb.n_c, "fit_io: z0 has shape ",
              z0.sizes(), "; expected [n_p, n_c] = [", pb.prep.n_p(), ", ", pb.n_c, "]");
  pb.f0 = torch::full({pb.n_c}, o.f0(), torch::kFloat64);
  pb.comm = o.parallel().communicator;
  pb.n_values = std::max(1.0, pb.comm.sum(static_cast<double>(pb.prep.n_values())));
  return pb;
}

/// The table step's backtracking from B towards the solution X: the solution assumes S and F of the current
/// tables; halve the step towards it until the true loss (S recomputed) does not rise. B + t (X - B) stays
/// non-negative. A solve the budget ended (X undefined) leaves B (and its loss) as it is, as does a budget with no
/// time left for a shorter step's loss pass.
void backtrack(const IoProblem& pb, const torch::Tensor& X, const torch::Tensor& z, double loss_pass_s,
               const std::function<bool(double)>& spent, torch::Tensor& B, double& loss) {
  double t = 1.0;
  for (int k = 0; k < 8 && X.defined(); ++k, t *= 0.5) {
    if (k > 0 && spent(loss_pass_s)) break;
    auto B_try = B + t * (X - B);
    const double l = loss_of(pb, B_try, z);
    if (l <= loss) {
      B = B_try;
      loss = l;
      break;
    }
  }
}

std::unique_ptr<FittedSvbrdf> run_io(PreparedObservations prep, const torch::Tensor& B0, const torch::Tensor& z0,
                                     const BaselineOptions& o, const IoOptions& io, const Budget& budget) {
  // The clock is the budget's: from the start of the fit, its k-means start included, as DEN's is.
  auto elapsed = [&] { return budget.elapsed(); };
  IoProblem pb = make_problem(std::move(prep), B0, z0, o, io);
  // A data-parallel fit: the ranks decide together (any rank's spent budget or stop request) and their z and
  // table steps run whole (a step cut on one rank only would leave the ranks with different tables).
  const bool parallel = pb.comm.distributed();
  const Budget unlimited(0.0);
  const Budget& step_budget = parallel ? unlimited : budget;
  const std::function<bool(double)> spent = [&](double reserve) {
    return parallel ? pb.comm.max(budget.spent(reserve) ? 1.0 : 0.0) > 0 : budget.spent(reserve);
  };
  auto B = B0.to(torch::kFloat64);
  auto z = z0.to(torch::kFloat64);
  std::vector<TracePoint> trace;
  auto record = [&](double mse) {
    trace.push_back({elapsed(), mse});
    if (o.on_iteration()) o.on_iteration()(trace.back());
  };
  auto gen = at::detail::createCPUGenerator(o.seed());
  const double loss_start = elapsed();
  double loss = loss_of(pb, B, z);
  // What a table step must leave for its line search: one loss pass, measured here (with a margin).
  const double loss_pass_s = 1.2 * pb.comm.max(elapsed() - loss_start);
  double solve_s = -1;  // the last table solve's seconds (-1: none yet)
  record(loss);
  std::string stop = "iterations";
  int64_t it = 0;
  while (o.max_iterations() == 0 || it < o.max_iterations()) {
    if (spent(0.0)) {
      stop = "seconds";
      break;
    }
    ++it;
    const double before = loss;
    if (io.update_z()) {
      auto zs = z_step(pb, B, z, step_budget);
      z = zs.z;
      if (!zs.complete) {  // part of the points updated, each to its optimum: a valid state, its loss unmeasured
        stop = "seconds";
        break;
      }
      loss = zs.mse;
      record(loss);
      if (io.after_z_step() && !io.after_z_step()(B, z)) {
        stop = "caller";
        break;
      }
    }
    if (!io.update_tables()) break;  // (stop stays "iterations": the one z step asked for is done)
    // The table step's sums leave time for its solve (the last one's time with a margin of a fifth; before the
    // first, a loss pass, which takes about as long as a solve) and the loss pass after it.
    const double sums_reserve = loss_pass_s + (solve_s >= 0 ? 1.2 * solve_s : loss_pass_s);
    if (spent(sums_reserve)) {
      stop = "seconds";
      break;
    }
    // Table step: the tables' solution, then backtracking towards it.
    auto X = table_solution(pb, B, z, io.smoothness(), step_budget, sums_reserve, loss_pass_s, gen, &solve_s);
    solve_s = pb.comm.max(solve_s);
    backtrack(pb, X, z, loss_pass_s, spent, B, loss);
    record(loss);
    if (spent(0.0)) {  // (a step the budget cut short says nothing about convergence)
      stop = "seconds";
      break;
    }
    if (before > 0 && (before - loss) / before < o.tolerance()) {
      stop = "converged";
      break;
    }
  }
  z = pb.comm.all_gather_rows(z.contiguous());  // every rank's points' weights, in rank order
  auto result = make_tabulated_fit("io", z, pb.model(B));
  result->trace = std::move(trace);
  result->stop_reason = stop;
  result->iterations = it;
  return result;
}

}  // namespace

}  // namespace den
