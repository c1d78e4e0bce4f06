// DSC baseline (Lensch et al. 2003 style, docs/design.md 7): hard clusters, one Cook-Torrance (Beckmann) BRDF each.
#include <den/train/baselines/dsc.h>
#include <den/util/tensor_options.h>

#include <den/brdf/fresnel.h>
#include <den/train/init.h>
#include <den/util/checks.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <vector>
#include <limits>

namespace den {
namespace {


// Denominators of the 2x2 normal equations are floored here: a sum of squares that is exactly 0 (no radiance,
// or a lobe that no observation reaches) then gives a 0 coefficient instead of 0 / 0.
constexpr double kMinNormal = 1e-300;
// The unconstrained 2x2 solution is trusted only when the normal matrix is this far from singular (relative
// to its diagonal): a diffuse-looking lobe (alpha near 1) makes the k_d and k_s columns nearly parallel, and the
// one-variable candidates of the active set are then the stable answer.
constexpr double kMinRelativeDet = 1e-12;
// The alpha grid (log-spaced) and its refinement. 0.02 is near mirror-like for the directional rigs' light
// spacing; 1.0 is a nearly flat lobe, past which the specular term looks diffuse and alpha is not identifiable.
constexpr double kAlphaMin = 0.02, kAlphaMax = 1.0;
constexpr int64_t kAlphaGrid = 40;
constexpr int kGoldenSteps = 30;  // interval shrinks by 0.618^30 ~ 5e-7 of a grid step (in log alpha)
// The F0 grid (log-spaced up to 1, a metal's white F0). 0.01 is below every common dielectric (water 0.02, glass
// 0.04); below it the Schlick term alone would carry the specular lobe, which no photometric rig can show.
constexpr double kF0Min = 0.01;
constexpr int64_t kF0Grid = 25;

// The training data in float64, flattened per point: what both the fit and the reassignment read.
struct DscData {
  torch::Tensor Y;         // [n_p, m, C] target, zero where masked
  torch::Tensor R;         // [n_p, m, C] radiance L (i.n) M
  torch::Tensor M;         // [n_p, m] bool
  std::array<torch::Tensor, 4> cos;  // (i.n, o.n, h.n, i.h), each [n_p, m]
};

DscData make_data(const PreparedObservations& obs) {
  DscData d;
  d.M = obs.mask;
  d.cos = dsc_cosines(obs.cosines.to(torch::kFloat64));
  d.Y = obs.target.to(torch::kFloat64).contiguous();
  d.R = obs.radiance.to(torch::kFloat64).contiguous();
  return d;
}

// The valid observations of one cluster's points, as flat vectors.
// With spec(F0) = base (F0 (1 - s5) + s5), s5 = (1 - i.h)^5, the normal equations' sums are base (or base^2)
// against right-hand sides that do not depend on alpha: w1 and w2 are built once per cluster, so a pass over the
// data for one alpha is the lobe and two matrix products.
struct ClusterData {
  std::array<torch::Tensor, 4> cos;  // [N] each
  torch::Tensor w1;                  // [N, 4C]: (r^2 / pi)(1 - s5), (r^2 / pi) s5, y r (1 - s5), y r s5
  torch::Tensor w2;                  // [N, 3C]: r^2 (1 - s5)^2, r^2 (1 - s5) s5, r^2 s5^2
  torch::Tensor Saa, Sya, Syy;       // [1, 1, C]: the k_d column a = r / pi and the target y
  bool fresnel_visible = false;      // some observation has i.h < 1 (never in a co-located rig)
  int64_t C = 0;
  int64_t N_all = 0;                 // valid observations over every rank's points
  Communicator comm;                 // a data-parallel fit: every sum below is over the ranks
  int64_t N() const { return cos[0].size(0); }  // this rank's
  int64_t n_values() const { return N_all * C; }
};

ClusterData gather_cluster(const DscData& d, const torch::Tensor& points, const Communicator& comm) {
  const int64_t C = d.Y.size(2);
  auto valid = d.M.index_select(0, points).reshape({-1}).nonzero().squeeze(1);
  ClusterData c;
  c.C = C;
  c.comm = comm;
  auto y = d.Y.index_select(0, points).reshape({-1, C}).index_select(0, valid);
  auto r = d.R.index_select(0, points).reshape({-1, C}).index_select(0, valid);
  for (int k = 0; k < 4; ++k) c.cos[k] = d.cos[k].index_select(0, points).reshape({-1}).index_select(0, valid);
  auto a = r / M_PI;
  c.Saa = (a * a).sum(0).view({1, 1, C});
  c.Sya = (y * a).sum(0).view({1, 1, C});
  c.Syy = (y * y).sum(0).view({1, 1, C});
  // i.h clamped into [0, 1] as cook_torrance_specular does: s5 is its Schlick weight.
  auto s5 = schlick_weight(c.cos[3].clamp(0.0, 1.0).unsqueeze(1)), t5 = 1.0 - s5;  // [N, 1]
  auto rr = r * r, rra = rr / M_PI, yr = y * r;
  c.w1 = torch::cat({rra * t5, rra * s5, yr * t5, yr * s5}, 1);
  c.w2 = torch::cat({rr * (t5 * t5), rr * (t5 * s5), rr * (s5 * s5)}, 1);
  c.fresnel_visible = c.N() > 0 && (c.cos[3] < 1.0).any().item<bool>();
  c.N_all = c.N();
  if (comm.distributed()) {  // the cluster's sums, count and Fresnel visibility over every rank's points
    auto sums = torch::cat({c.Saa.reshape({-1}), c.Sya.reshape({-1}), c.Syy.reshape({-1}),
                            torch::tensor({static_cast<double>(c.N()), c.fresnel_visible ? 1.0 : 0.0}, kF64)});
    comm.sum(sums);
    c.Saa = sums.narrow(0, 0, C).view({1, 1, C});
    c.Sya = sums.narrow(0, C, C).view({1, 1, C});
    c.Syy = sums.narrow(0, 2 * C, C).view({1, 1, C});
    c.N_all = static_cast<int64_t>(std::llround(sums[3 * C].item<double>()));
    c.fresnel_visible = sums[3 * C + 1].item<double>() > 0;
  }
  return c;
}

struct LinearFit {
  torch::Tensor kd, ks;  // [G, F, C]
  torch::Tensor loss;    // [G, F]: squared error summed over the cluster's valid values
};

// The sums of the normal equations for each alpha of `alphas` [G], in a form where F0 is free: with
// spec(F0) = F0 u + v (u = base (1 - s5), v = base s5, base = D G1 G1 / 4 (i.n)(o.n)), every sum that involves
// the k_s column is a polynomial of degree <= 2 in F0, so one pass over the observations serves every F0.
struct Moments {
  torch::Tensor Saa, Sya, Syy;       // [1, 1, C]
  torch::Tensor Sau, Sav, Syu, Syv;  // [G, 1, C]
  torch::Tensor Suu, Suv, Svv;       // [G, 1, C]
};

Moments moments(const ClusterData& c, const torch::Tensor& alphas) {
  const int64_t C = c.C;
  auto S = c.N() > 0 ? cook_torrance_lobe_moments(c.cos[0], c.cos[1], c.cos[2], alphas, c.w1, c.w2).contiguous()
                     : torch::zeros({alphas.size(0), 7 * C}, kF64);  // [G, 7C]
  c.comm.sum(S);  // every rank's observations of the cluster
  auto S1 = S.narrow(1, 0, 4 * C), S2 = S.narrow(1, 4 * C, 3 * C);
  auto part = [&](const torch::Tensor& S, int64_t j) { return S.narrow(1, j * C, C).unsqueeze(1); };  // [G, 1, C]
  Moments m;
  m.Saa = c.Saa; m.Sya = c.Sya; m.Syy = c.Syy;
  m.Sau = part(S1, 0); m.Sav = part(S1, 1); m.Syu = part(S1, 2); m.Syv = part(S1, 3);
  m.Suu = part(S2, 0); m.Suv = part(S2, 1); m.Svv = part(S2, 2);
  return m;
}

// For each alpha of the moments [G] and each F0 of `f0s` [F]: the non-negative least squares (k_d, k_s) per
// channel of
//   y ~ k_d (r / pi) + k_s (spec r),
// in closed form. The objective is a convex quadratic, so the NNLS optimum is the best feasible one of the four
// active-set candidates: both free (the unconstrained solution, if non-negative), k_s = 0, k_d = 0, both 0.
LinearFit solve_linear(const Moments& m, const torch::Tensor& f0s) {
  auto f = f0s.view({1, -1, 1});                                            // [1, F, 1]
  auto Sab = f * m.Sau + m.Sav;                                             // [G, F, C]
  auto Syb = f * m.Syu + m.Syv;
  auto Sbb = f * f * m.Suu + 2.0 * f * m.Suv + m.Svv;
  auto Saa = m.Saa.expand_as(Sab), Sya = m.Sya.expand_as(Sab), Syy = m.Syy.expand_as(Sab);

  auto loss_of = [&](const torch::Tensor& kd, const torch::Tensor& ks) {
    return Syy - 2.0 * kd * Sya - 2.0 * ks * Syb + kd * kd * Saa + 2.0 * kd * ks * Sab + ks * ks * Sbb;
  };
  auto det = Saa * Sbb - Sab * Sab;
  auto det_safe = det.clamp_min(kMinNormal);
  auto kd_u = (Sbb * Sya - Sab * Syb) / det_safe;
  auto ks_u = (Saa * Syb - Sab * Sya) / det_safe;
  auto free_ok = (det > kMinRelativeDet * Saa * Sbb) & (kd_u >= 0) & (ks_u >= 0);
  auto kd_1 = (Sya / Saa.clamp_min(kMinNormal)).clamp_min(0.0);
  auto ks_2 = (Syb / Sbb.clamp_min(kMinNormal)).clamp_min(0.0);
  auto zero = torch::zeros_like(Saa);
  auto inf = torch::full_like(Saa, std::numeric_limits<double>::infinity());
  auto kd = torch::stack({kd_u, kd_1, zero, zero});  // [4, G, F, C]
  auto ks = torch::stack({ks_u, zero, ks_2, zero});
  auto loss = torch::stack({torch::where(free_ok, loss_of(kd_u, ks_u), inf), loss_of(kd_1, zero),
                            loss_of(zero, ks_2), Syy});
  auto best = loss.argmin(0, true);  // [1, G, F, C]
  LinearFit out;
  out.kd = kd.gather(0, best).squeeze(0);
  out.ks = ks.gather(0, best).squeeze(0);
  // The expanded quadratic cancels to rounding near a perfect fit; a sum of squares is never below 0.
  out.loss = loss.gather(0, best).squeeze(0).clamp_min(0.0).sum(-1);
  return out;
}

struct ClusterFit {
  double alpha = 0, f0 = 0;
  torch::Tensor kd, ks;  // [C]
};

// Golden-section search of f on [lo, hi] (f need not be unimodal there: the caller keeps the best point seen).
template <class F>
std::pair<double, double> golden_section(F&& f, double lo, double hi, int steps) {
  const double phi = (std::sqrt(5.0) - 1.0) / 2.0;
  double x1 = hi - phi * (hi - lo), x2 = lo + phi * (hi - lo);
  double f1 = f(x1), f2 = f(x2);
  for (int k = 0; k < steps; ++k) {
    if (f1 < f2) {
      hi = x2; x2 = x1; f2 = f1;
      x1 = hi - phi * (hi - lo); f1 = f(x1);
    } else {
      lo = x1; x1 = x2; f1 = f2;
      x2 = lo + phi * (hi - lo); f2 = f(x2);
    }
  }
  return f1 < f2 ? std::pair{x1, f1} : std::pair{x2, f2};
}

// Joint search over (alpha, F0): a log-spaced grid of both; golden-section refinement in log alpha (F0 profiled
// over its grid: the F0 axis costs broadcasts, not a pass over the data), then in log F0 at that alpha. The best
// point seen is kept, so the result is never worse than the grid.
// F0 is kept only where the data show it. `f0_fixed` (the start) is held when no observation shows Fresnel
// (co-located, i.h = 1: F = F0 and only k_s F0 is measured) and when fitting F0 lowers the loss by no more than
// fitting one more free parameter to noise would: by Akaike's criterion for Gaussian errors, unless
// n ln(loss_held / loss_fitted) > 2 over the cluster's n values. In DiLiGenT's rig (1 - i.h)^5 is so small that
// the gain is ~1e-7 of the loss and F0 would otherwise wander to the grid's ends, k_s with it.
ClusterFit fit_cluster(const ClusterData& c, double f0_fixed, int64_t C) {
  ClusterFit out;
  out.f0 = f0_fixed;
  if (c.N_all == 0) {  // no valid observation: nothing to fit, a black cluster
    out.alpha = std::sqrt(kAlphaMin * kAlphaMax);
    out.kd = torch::zeros({C}, kF64);
    out.ks = torch::zeros({C}, kF64);
    return out;
  }
  auto log_alpha_grid = torch::linspace(std::log(kAlphaMin), std::log(kAlphaMax), kAlphaGrid, kF64);
  auto grid_m = moments(c, log_alpha_grid.exp());
  const bool fit_f0 = c.fresnel_visible;
  // The F0 candidates: the log grid, then f0_fixed itself (last; exp(log x) may round away from it).
  auto f0_held = torch::full({1}, f0_fixed, kF64);
  auto f0_grid = fit_f0 ? torch::cat({torch::linspace(std::log(kF0Min), 0.0, kF0Grid, kF64).exp(), f0_held})
                        : f0_held;
  const int64_t n_f0 = f0_grid.size(0);

  // Best (log alpha, F0) seen, and best log alpha with F0 held.
  double best = std::numeric_limits<double>::infinity(), best_la = 0, best_f0 = f0_fixed;
  double held = best, held_la = 0;
  auto consider = [&](double la, const torch::Tensor& loss_f) {  // loss_f [n_f0] at log alpha la
    const int64_t k = loss_f.argmin().item<int64_t>();
    const double lk = loss_f[k].item<double>(), lh = loss_f[n_f0 - 1].item<double>();
    if (lk < best) { best = lk; best_la = la; best_f0 = f0_grid[k].item<double>(); }
    if (lh < held) { held = lh; held_la = la; }
    return lk;
  };
  auto grid_loss = solve_linear(grid_m, f0_grid).loss;  // [G, n_f0]
  for (int64_t g = 0; g < kAlphaGrid; ++g) consider(log_alpha_grid[g].item<double>(), grid_loss[g]);

  // 1. log alpha between the best grid alpha's neighbours, F0 profiled.
  const int64_t g = (log_alpha_grid - best_la).abs().argmin().item<int64_t>();
  const double a_lo = log_alpha_grid[std::max<int64_t>(g - 1, 0)].item<double>();
  const double a_hi = log_alpha_grid[std::min<int64_t>(g + 1, kAlphaGrid - 1)].item<double>();
  golden_section(
      [&](double la) {
        return consider(la, solve_linear(moments(c, torch::full({1}, std::exp(la), kF64)), f0_grid).loss[0]);
      },
      a_lo, a_hi, kGoldenSteps);
  if (fit_f0) {
    // 2. log F0 at that alpha, between the grid neighbours of the best F0 (one pass over the data for the lot).
    auto mom = moments(c, torch::full({1}, std::exp(best_la), kF64));
    auto log_f0_grid = f0_grid.narrow(0, 0, kF0Grid).log();
    const int64_t fk = (log_f0_grid - std::log(best_f0)).abs().argmin().item<int64_t>();
    const double f_lo = log_f0_grid[std::max<int64_t>(fk - 1, 0)].item<double>();
    const double f_hi = log_f0_grid[std::min<int64_t>(fk + 1, kF0Grid - 1)].item<double>();
    auto [lf, l] = golden_section(
        [&](double lf) { return solve_linear(mom, torch::full({1}, std::exp(lf), kF64)).loss.item<double>(); },
        f_lo, f_hi, kGoldenSteps);
    if (l < best) { best = l; best_f0 = std::exp(lf); }
    const double n_values = static_cast<double>(c.n_values());
    const bool shows_f0 = best > 0 ? n_values * std::log(held / best) > 2.0 : held > 0;
    if (!shows_f0) { best = held; best_la = held_la; best_f0 = f0_fixed; }
  }
  out.alpha = std::exp(best_la);
  out.f0 = best_f0;
  auto fit = solve_linear(moments(c, torch::full({1}, out.alpha, kF64)), torch::full({1}, out.f0, kF64));
  out.kd = fit.kd[0][0];
  out.ks = fit.ks[0][0];
  return out;
}

// Each point's squared error under every cluster's BRDF, [n_c, n_p]. Fused (den/brdf/cook_torrance.h): no
// [n_p, m, C] rendering per cluster with its temporaries. One evaluation per pass serves both the pass's training MSE (the current labels' entries) and the reassignment.
torch::Tensor point_errors(const DscData& d, const CookTorranceClusters& p) {
  return cook_torrance_point_sse(d.cos, d.R, d.Y, p.kd, p.ks, p.alpha, p.f0);
}

// The training MSE of `labels` from point_errors, over every rank's points.
double dsc_training_mse(const DscData& d, const torch::Tensor& E, const torch::Tensor& labels, const Communicator& comm) {
  double n_values = static_cast<double>(d.M.sum().item<int64_t>() * d.Y.size(2));
  double sse = n_values > 0 ? E.gather(0, labels.unsqueeze(0)).sum().item<double>() : 0.0;
  if (comm.distributed()) {
    auto t = torch::tensor({sse, n_values}, kF64);
    comm.sum(t);
    sse = t[0].item<double>();
    n_values = t[1].item<double>();
  }
  if (n_values == 0) return 0.0;
  return sse / n_values;
}


// Lensch's reassignment from point_errors E [n_c, n_p]: a point moves only when another cluster is strictly
// better (so ties, and points without valid observations, stay put).
torch::Tensor reassign(const torch::Tensor& E, const torch::Tensor& labels) {
  auto best = E.min(0);
  auto current = E.gather(0, labels.unsqueeze(0)).squeeze(0);
  return torch::where(std::get<0>(best) < current, std::get<1>(best), labels);
}


// The start: every cluster at F0 = f0 and the middle alpha of the search range (geometric mean), no specular,
// and its k_d the mean diffuse estimate of its points over every rank.
CookTorranceClusters start_clusters(const InitResult& init, const torch::Tensor& labels, int64_t n_c, int64_t C,
                                    double f0, const Communicator& comm) {
  CookTorranceClusters p;
  p.f0 = torch::full({n_c}, f0, kF64);
  p.alpha = torch::full({n_c}, std::sqrt(kAlphaMin * kAlphaMax), kF64);
  p.ks = torch::zeros({n_c, C}, kF64);
  auto kd_sums = torch::zeros({n_c, C}, kF64).index_add_(0, labels, init.diffuse.to(torch::kFloat64));
  auto counts = torch::bincount(labels, {}, n_c).to(torch::kFloat64);
  comm.sum(kd_sums);
  comm.sum(counts);
  p.kd = kd_sums / counts.clamp_min(1.0).unsqueeze(1);
  return p;
}

// What the passes of one DSC fit share: the data, the options, the clock, and how long the refits took so far
// (what the next refit is expected to take). A data-parallel fit sums over the ranks' points and takes every
// decision together: any rank's spent budget or stop request, the slowest rank's clock.
struct DscPasses {
  DscPasses(const DscData& data, const BaselineOptions& o, const Budget& b, int64_t n_c)
      : d(data), options(o), comm(o.parallel().communicator), budget(b), refit_s(static_cast<size_t>(n_c), 0.0) {}

  const DscData& d;
  const BaselineOptions& options;
  const Communicator& comm;
  const Budget& budget;
  double errors_pass_s = 0;                    // one point_errors pass, with a margin: what the refits leave
  std::vector<double> refit_s;                 // each cluster's last refit, seconds (0: none yet)
  double refit_total_s = 0, refit_points = 0;  // every refit so far: seconds, points

  // Whether less than `reserve` seconds are left, on any rank.
  bool spent(double reserve) const {
    return comm.distributed() ? comm.max(budget.spent(reserve) ? 1.0 : 0.0) > 0 : budget.spent(reserve);
  }

  // One pass of refits with the labels fixed: each cluster's BRDF fitted to its points. `cut_short` when the
  // budget ran out first: the clusters not refitted keep their BRDF.
  CookTorranceClusters refit(const CookTorranceClusters& p, const torch::Tensor& labels, bool first_pass,
                             bool& cut_short) {
    const int64_t n_c = p.kd.size(0), C = p.kd.size(1);
    CookTorranceClusters q = p;
    q.kd = p.kd.clone();
    q.ks = p.ks.clone();
    q.alpha = p.alpha.clone();
    q.f0 = p.f0.clone();
    cut_short = false;
    auto members = torch::bincount(labels, {}, n_c);  // each cluster's points over every rank
    comm.sum(members);
    // The first pass refits the smallest clusters first: the first refit of all, which has no estimate, is then
    // the cheapest, and the larger ones are estimated from it (each refit is its own least squares, so the order
    // changes nothing but which clusters a spent budget leaves as they were).
    const auto order = first_pass ? std::get<1>(torch::sort(members, /*stable=*/true, 0, false))
                                  : torch::arange(n_c, torch::kInt64);
    for (int64_t k = 0; k < n_c; ++k) {
      const int64_t c = order[k].item<int64_t>();
      // A refit is expected to take as long as the same cluster's last one; in the first pass, the refits so far
      // per point times its points.
      const double expected = refit_s[c] > 0 ? refit_s[c]
                              : refit_points > 0 ? refit_total_s / refit_points * members[c].item<double>() : 0.0;
      if ((k > 0 || !first_pass) && spent(errors_pass_s + expected)) {
        cut_short = true;
        break;
      }
      auto points = (labels == c).nonzero().squeeze(1);
      if (members[c].item<int64_t>() == 0) continue;  // emptied by reassignment: keep its BRDF, it may win points back
      const double refit_start = budget.elapsed();
      auto fit = fit_cluster(gather_cluster(d, points, comm), options.f0(), C);
      refit_s[c] = comm.max(budget.elapsed() - refit_start);
      refit_total_s += refit_s[c];
      refit_points += members[c].item<double>();
      q.kd[c].copy_(fit.kd);
      q.ks[c].copy_(fit.ks);
      q.alpha[c] = fit.alpha;
      q.f0[c] = fit.f0;
    }
    return q;
  }
};

}  // namespace

std::unique_ptr<FittedSvbrdf> fit_dsc(const PreparedObservations& train, const BaselineOptions& options) {
  const Budget budget(options.seconds());
  auto elapsed = [&] { return budget.elapsed(); };
  TORCH_CHECK(options.n_c() >= 1, "fit_dsc: options.n_c (clusters) must be >= 1, got ", options.n_c());
  TORCH_CHECK(options.f0() >= 0.0 && options.f0() <= 1.0, "fit_dsc: options.f0 must be in [0, 1], got ",
              options.f0());
  torch::NoGradGuard no_grad;
  const int64_t n_c = options.n_c(), C = train.channels();

  // The k-means start shared with DEN: a low quantile of each point's reflectance, k-means++ on it in RGB.
  auto init = kmeans_start(train, options);
  torch::Tensor labels = init.labels.to(torch::kInt64);
  DscData d = make_data(train);
  const auto& comm = options.parallel().communicator;
  // F0 is fitted per cluster with alpha, k_d and k_s. It shows only in (1 - i.h)^5, which is below 1e-4 for most
  // half angles of a photometric-stereo rig (i.h > 0.85 when lights are within ~60 degrees of the view), so it is
  // weakly identified there: k_s F0 is what the data pin down. options.f0() is the start and the value held in a
  // co-located rig (i.h = 1), where F0 cannot be told from the scale of k_s at all.
  CookTorranceClusters p = start_clusters(init, labels, n_c, C, options.f0(), comm);
  DscPasses passes(d, options, budget, n_c);

  auto record = [&](double mse) { return TracePoint{elapsed(), mse}; };
  const double errors_start = elapsed();
  std::vector<TracePoint> trace{record(dsc_training_mse(d, point_errors(d, p), labels, comm))};
  passes.errors_pass_s = 1.2 * comm.max(elapsed() - errors_start);  // what the refits leave
  if (options.on_iteration()) options.on_iteration()(trace.back());

  std::string stop_reason = "converged";
  int64_t iterations = 0;
  double previous = trace.back().mse;
  CookTorranceClusters best_p = p;
  torch::Tensor best_labels = labels;
  while (true) {
    if (passes.spent(passes.errors_pass_s)) {  // not even one refit and its errors fit in what is left
      stop_reason = "seconds";
      break;
    }
    bool cut_short = false;
    CookTorranceClusters q = passes.refit(p, labels, iterations == 0, cut_short);
    auto E = point_errors(d, q);
    const double mse = dsc_training_mse(d, E, labels, comm);
    ++iterations;
    trace.push_back(record(mse));
    if (options.on_iteration()) options.on_iteration()(trace.back());
    // Each step (refit with labels fixed, reassignment with BRDFs fixed) cannot raise the loss but for the
    // alpha search missing a global minimum: keep the best state seen.
    const bool improved = mse <= previous;
    if (improved) {
      best_p = q;
      best_labels = labels;
    }
    if (cut_short) {
      stop_reason = "seconds";
      break;
    }
    if (!improved || std::abs(previous - mse) <= options.tolerance() * std::max(previous, 1e-300)) break;
    const char* why = budget_spent(options, iterations, comm.max(elapsed()));
    if (comm.distributed() && comm.max(stop_requested() ? 1.0 : 0.0) > 0) why = "stop request";  // any rank's
    if (why) {
      stop_reason = why;
      break;
    }
    auto next = reassign(E, labels);
    auto moved = torch::full({1}, (next != labels).sum().item<int64_t>(), torch::kInt64);
    comm.sum(moved);
    if (moved.item<int64_t>() == 0) break;  // converged: the refit would reproduce q
    previous = mse;
    p = q;
    labels = next;
  }

  best_labels = comm.all_gather_rows(best_labels.contiguous());  // every rank's points, in rank order
  auto fitted = make_dsc_fit(best_labels, best_p);
  fitted->trace = std::move(trace);
  fitted->stop_reason = stop_reason;
  fitted->iterations = iterations;
  return fitted;
}

}  // namespace den
