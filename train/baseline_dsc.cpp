// DSC baseline (Lensch et al. 2003 style, DESIGN.md 7): hard clusters, one Cook-Torrance (Beckmann) BRDF each.
#include <train/baseline_dsc.h>

#include <train/init.h>
#include <den/util/checks.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

namespace den {
namespace {

const auto kF64 = torch::TensorOptions().dtype(torch::kFloat64);

// sin(theta) is floored here so a = cos / (alpha sin) stays finite at the normal (sin = 0): there a ~ 1e12 /
// alpha, erf(a) = 1 and exp(-a^2) = 0 in float64, which is the limit G1 / cos = 1.
constexpr double kMinSine = 1e-12;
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
// Grid values x observations per batch of the [G, N] specular matrix (256 KB in float64). Measured on the
// project's 2-core machine: elementwise ops on [40, 16000] temporaries ran ~50 times slower per element than on
// [40, 1000] ones (fresh large allocations page-fault; small ones are reused from cache), 1.2 s vs 0.2 s for the
// test capture's whole fit.
constexpr int64_t kMaxBatchElements = int64_t{1} << 15;

// The training data in float64, flattened per point: what both the fit and the reassignment read.
struct Data {
  torch::Tensor Y;         // [n_p, m, C] target, zero where masked
  torch::Tensor R;         // [n_p, m, C] radiance L (i.n) M
  torch::Tensor M;         // [n_p, m] bool
  std::array<torch::Tensor, 4> cos;  // (i.n, o.n, h.n, i.h), each [n_p, m]
};

Data make_data(const Observations& obs) {
  Data d;
  d.M = obs.M;
  auto Mf = obs.M.to(torch::kFloat64).unsqueeze(-1);
  auto I = obs.I.to(torch::kFloat64);
  d.cos = dsc_cosines(obs.P.to(torch::kFloat64));
  d.Y = (I * Mf).contiguous();
  d.R = (obs.L.to(torch::kFloat64).expand_as(I) * d.cos[0].unsqueeze(-1) * Mf).contiguous();
  return d;
}

// The valid observations of one cluster's points, as flat vectors.
struct ClusterData {
  torch::Tensor y, r;                // [N, C]
  std::array<torch::Tensor, 4> cos;  // [N] each
  int64_t N() const { return y.size(0); }
};

ClusterData gather_cluster(const Data& d, const torch::Tensor& points) {
  const int64_t C = d.Y.size(2);
  auto valid = d.M.index_select(0, points).reshape({-1}).nonzero().squeeze(1);
  ClusterData c;
  c.y = d.Y.index_select(0, points).reshape({-1, C}).index_select(0, valid);
  c.r = d.R.index_select(0, points).reshape({-1, C}).index_select(0, valid);
  for (int k = 0; k < 4; ++k) c.cos[k] = d.cos[k].index_select(0, points).reshape({-1}).index_select(0, valid);
  return c;
}

struct LinearFit {
  torch::Tensor kd, ks;  // [G, C]
  torch::Tensor loss;    // [G]: squared error summed over the cluster's valid values
};

// For each alpha of `alphas` [G]: the non-negative least squares (k_d, k_s) per channel of
//   y ~ k_d (r / pi) + k_s (spec r),
// in closed form. The objective is a convex quadratic, so the NNLS optimum is the best feasible one of the four
// active-set candidates: both free (the unconstrained solution, if non-negative), k_s = 0, k_d = 0, both 0.
LinearFit solve_linear(const ClusterData& c, const torch::Tensor& alphas, double f0) {
  const int64_t G = alphas.size(0), N = c.N(), C = c.y.size(1);
  auto a = c.r / M_PI;                                             // [N, C] the k_d column
  auto Saa = (a * a).sum(0).unsqueeze(0).expand({G, -1});          // [G, C]
  auto Sya = (c.y * a).sum(0).unsqueeze(0).expand({G, -1});
  auto Syy = (c.y * c.y).sum(0).unsqueeze(0).expand({G, -1});
  // The k_s column is spec r, spec [G, N]: its sums are accumulated over batches of observations.
  auto Sab = torch::zeros({G, C}, kF64), Sbb = torch::zeros({G, C}, kF64), Syb = torch::zeros({G, C}, kF64);
  auto f0_t = torch::full({1}, f0, kF64);
  auto alpha_col = alphas.unsqueeze(1);
  const int64_t batch = std::max<int64_t>(1, kMaxBatchElements / G);
  for (int64_t k = 0; k < N; k += batch) {
    const int64_t n = std::min(batch, N - k);
    auto cos = [&](int j) { return c.cos[j].narrow(0, k, n).unsqueeze(0); };
    auto spec = cook_torrance_specular(cos(0), cos(1), cos(2), cos(3), alpha_col, f0_t);  // [G, n]
    auto r = c.r.narrow(0, k, n), y = c.y.narrow(0, k, n);
    Sab.add_(spec.mm(r * r / M_PI));
    Sbb.add_((spec * spec).mm(r * r));
    Syb.add_(spec.mm(y * r));
  }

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
  auto kd = torch::stack({kd_u, kd_1, zero, zero});  // [4, G, C]
  auto ks = torch::stack({ks_u, zero, ks_2, zero});
  auto loss = torch::stack({torch::where(free_ok, loss_of(kd_u, ks_u), inf), loss_of(kd_1, zero),
                            loss_of(zero, ks_2), Syy});
  auto best = loss.argmin(0, true);  // [1, G, C]
  LinearFit f;
  f.kd = kd.gather(0, best).squeeze(0);
  f.ks = ks.gather(0, best).squeeze(0);
  // The expanded quadratic cancels to rounding near a perfect fit; a sum of squares is never below 0.
  f.loss = loss.gather(0, best).squeeze(0).clamp_min(0.0).sum(1);
  return f;
}

struct ClusterFit {
  double alpha = 0, f0 = 0;
  torch::Tensor kd, ks;  // [C]
};

// Grid search over alpha, then golden-section refinement in log alpha between the best grid value's neighbours.
ClusterFit fit_cluster(const ClusterData& c, double f0, int64_t C) {
  ClusterFit out;
  out.f0 = f0;
  if (c.N() == 0) {  // no valid observation: nothing to fit, a black cluster
    out.alpha = std::sqrt(kAlphaMin * kAlphaMax);
    out.kd = torch::zeros({C}, kF64);
    out.ks = torch::zeros({C}, kF64);
    return out;
  }
  auto log_grid = torch::linspace(std::log(kAlphaMin), std::log(kAlphaMax), kAlphaGrid, kF64);
  auto grid_loss = solve_linear(c, log_grid.exp(), f0).loss;
  const int64_t g = grid_loss.argmin().item<int64_t>();

  auto eval = [&](double log_alpha) {
    return solve_linear(c, torch::full({1}, std::exp(log_alpha), kF64), f0).loss.item<double>();
  };
  double best_x = log_grid[g].item<double>(), best_f = grid_loss[g].item<double>();
  double lo = log_grid[std::max<int64_t>(g - 1, 0)].item<double>();
  double hi = log_grid[std::min<int64_t>(g + 1, kAlphaGrid - 1)].item<double>();
  const double phi = (std::sqrt(5.0) - 1.0) / 2.0;
  double x1 = hi - phi * (hi - lo), x2 = lo + phi * (hi - lo);
  double f1 = eval(x1), f2 = eval(x2);
  for (int k = 0; k < kGoldenSteps; ++k) {
    if (f1 < f2) {
      hi = x2; x2 = x1; f2 = f1;
      x1 = hi - phi * (hi - lo); f1 = eval(x1);
    } else {
      lo = x1; x1 = x2; f1 = f2;
      x2 = lo + phi * (hi - lo); f2 = eval(x2);
    }
  }
  // Never worse than the grid: the loss need not be unimodal between the neighbours.
  if (f1 < best_f) { best_x = x1; best_f = f1; }
  if (f2 < best_f) { best_x = x2; best_f = f2; }
  out.alpha = std::exp(best_x);
  auto fit = solve_linear(c, torch::full({1}, out.alpha, kF64), f0);
  out.kd = fit.kd[0];
  out.ks = fit.ks[0];
  return out;
}

struct Params {
  torch::Tensor kd, ks;     // [n_c, C] float64
  torch::Tensor alpha, f0;  // [n_c] float64
  int64_t n_c() const { return alpha.size(0); }
};

// Rendered pixels [n_p, m, C] (float64) of cluster parameters gathered per point by `labels` [n_p].
torch::Tensor render_labels(const torch::Tensor& labels, const Params& p, const std::array<torch::Tensor, 4>& cos,
                            const torch::Tensor& R) {
  auto alpha = p.alpha.index_select(0, labels).unsqueeze(1);  // [n_p, 1]
  auto f0 = p.f0.index_select(0, labels).unsqueeze(1);
  auto spec = cook_torrance_specular(cos[0], cos[1], cos[2], cos[3], alpha, f0);  // [n_p, m]
  auto rho = p.kd.index_select(0, labels).unsqueeze(1) / M_PI +
             p.ks.index_select(0, labels).unsqueeze(1) * spec.unsqueeze(-1);
  return rho * R;
}

double training_mse(const Data& d, const torch::Tensor& labels, const Params& p) {
  const double n_values = static_cast<double>(d.M.sum().item<int64_t>() * d.Y.size(2));
  if (n_values == 0) return 0.0;
  return (render_labels(labels, p, d.cos, d.R) - d.Y).pow(2).sum().item<double>() / n_values;
}

// Lensch's reassignment: each point's squared error under every cluster's BRDF [n_c, n_p]; a point moves only
// when another cluster is strictly better (so ties, and points without valid observations, stay put).
torch::Tensor reassign(const Data& d, const torch::Tensor& labels, const Params& p) {
  const int64_t n_p = labels.size(0);
  std::vector<torch::Tensor> err;
  for (int64_t c = 0; c < p.n_c(); ++c) {
    auto all_c = torch::full({n_p}, c, torch::kInt64);
    err.push_back((render_labels(all_c, p, d.cos, d.R) - d.Y).pow(2).sum({1, 2}));
  }
  auto E = torch::stack(err);  // [n_c, n_p]
  auto best = E.min(0);
  auto current = E.gather(0, labels.unsqueeze(0)).squeeze(0);
  return torch::where(std::get<0>(best) < current, std::get<1>(best), labels);
}

class DscSvbrdf : public FittedSvbrdf {
 public:
  DscSvbrdf(torch::Tensor labels, Params params) : labels_(std::move(labels)), p_(std::move(params)) {}
  std::string method() const override { return "dsc"; }
  int64_t n_c() const override { return p_.n_c(); }

  torch::Tensor render(const Observations& obs) const override {
    TORCH_CHECK(obs.I.defined() && obs.I.dim() == 3 && obs.n_p() == labels_.size(0) &&
                    obs.channels() == p_.kd.size(1),
                "DSC render: obs.I must be [n_p, m, C] = [", labels_.size(0), ", m, ", p_.kd.size(1),
                "] (the fitted points and channels), got ", shape_string(obs.I));
    TORCH_CHECK(obs.P.defined() && obs.P.dim() == 3 && obs.P.size(0) == obs.n_p() && obs.P.size(1) == obs.m() &&
                    (obs.P.size(2) == 4 || obs.P.size(2) == 1),
                "DSC render: obs.P must be [n_p, m, 4] or [n_p, m, 1], got ", shape_string(obs.P));
    torch::NoGradGuard no_grad;
    Data d = make_data(obs);
    return render_labels(labels_, p_, d.cos, d.R).to(obs.I.scalar_type());
  }

  torch::Tensor weights() const override { return torch::one_hot(labels_, n_c()).to(torch::kFloat64); }

  nlohmann::json parameters() const override {
    nlohmann::json j;
    j["method"] = "dsc";
    j["model"] = "cook_torrance_beckmann_smith_schlick";
    j["n_c"] = n_c();
    auto counts = torch::bincount(labels_, {}, n_c());
    auto to_vec = [](const torch::Tensor& t) {
      auto c = t.contiguous();
      return std::vector<double>(c.data_ptr<double>(), c.data_ptr<double>() + c.numel());
    };
    j["clusters"] = nlohmann::json::array();
    for (int64_t c = 0; c < n_c(); ++c) {
      j["clusters"].push_back({{"k_d", to_vec(p_.kd[c])},
                               {"k_s", to_vec(p_.ks[c])},
                               {"alpha", p_.alpha[c].item<double>()},
                               {"f0", p_.f0[c].item<double>()},
                               {"points", counts[c].item<int64_t>()}});
    }
    return j;
  }

  std::map<std::string, torch::Tensor> state() const override {
    return {{"labels", labels_}, {"kd", p_.kd}, {"ks", p_.ks}, {"alpha", p_.alpha}, {"f0", p_.f0}};
  }

 private:
  torch::Tensor labels_;  // [n_p] int64
  Params p_;
};

using Clock = std::chrono::steady_clock;

}  // namespace

torch::Tensor cook_torrance_specular(const torch::Tensor& cos_i, const torch::Tensor& cos_o,
                                     const torch::Tensor& cos_h, const torch::Tensor& cos_d,
                                     const torch::Tensor& alpha, const torch::Tensor& f0) {
  TORCH_CHECK(cos_i.is_floating_point(), "cook_torrance_specular: cos_i must be floating, got ",
              cos_i.scalar_type());
  auto alpha_t = alpha.to(cos_i.scalar_type());
  auto a2 = alpha_t * alpha_t;
  // Normalised Beckmann NDF (den::beckmann_ndf's lobe). h.n is floored at kMinCosine (brdf_options.h): there
  // tan^2 = 1e6 and exp(-tan^2 / alpha^2) underflows to 0, the lobe's limit at theta_h = pi/2.
  auto ch = cos_h.clamp(kMinCosine, 1.0);
  auto ch2 = ch * ch;
  auto tan2 = (1.0 - ch2) / ch2;
  auto D = torch::exp(-tan2 / a2) / (M_PI * a2 * ch2 * ch2);
  // Smith G1 of the Beckmann NDF over (k.n), exact erf form: G1 = 2 / (1 + erf(a) + exp(-a^2) / (a sqrt(pi)))
  // with a = cos / (alpha sin), so G1 / cos = 2 / (cos (1 + erf(a)) + alpha sin exp(-a^2) / sqrt(pi)): finite at
  // cos = 0 (-> 2 sqrt(pi) / alpha) and exactly 1 at the normal, no floor on cos needed.
  auto g1_over_cos = [&](const torch::Tensor& cos_k) {
    auto c = cos_k.clamp(0.0, 1.0);
    auto s = torch::sqrt((1.0 - c * c).clamp_min(0.0));
    auto a = c / (alpha_t * s.clamp_min(kMinSine));
    return 2.0 / (c * (1.0 + torch::erf(a)) + alpha_t * s * torch::exp(-a * a) / std::sqrt(M_PI));
  };
  auto x = 1.0 - cos_d.clamp(0.0, 1.0);
  auto x2 = x * x;
  auto F = f0 + (1.0 - f0) * (x2 * x2 * x);  // Schlick's (1 - i.h)^5, as products (pow is slower)
  return D * g1_over_cos(cos_i) * g1_over_cos(cos_o) * F.to(cos_i.scalar_type()) / 4.0;
}

std::array<torch::Tensor, 4> dsc_cosines(const torch::Tensor& P) {
  TORCH_CHECK(P.defined() && P.dim() >= 1 && (P.size(-1) == 4 || P.size(-1) == 1),
              "dsc_cosines: P must be [..., 4] (i.n, o.n, h.n, i.h) or [..., 1] (i.n, co-located), got ",
              P.defined() ? shape_string(P) : std::string("undefined"));
  auto Pc = P.clamp(0.0, 1.0);
  if (P.size(-1) == 1) {
    auto ci = Pc.select(-1, 0);
    // Co-located: i = o = h, so o.n = h.n = i.n and i.h = 1 (F = F0).
    return {ci, ci, ci, torch::ones_like(ci)};
  }
  return {Pc.select(-1, 0), Pc.select(-1, 1), Pc.select(-1, 2), Pc.select(-1, 3)};
}

std::unique_ptr<FittedSvbrdf> fit_dsc(const Observations& train, const BaselineOptions& options) {
  const auto start = Clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(Clock::now() - start).count(); };
  TORCH_CHECK(options.n_c() >= 1, "fit_dsc: options.n_c (clusters) must be >= 1, got ", options.n_c());
  TORCH_CHECK(options.f0() >= 0.0 && options.f0() <= 1.0, "fit_dsc: options.f0 must be in [0, 1], got ",
              options.f0());
  validate(train, "fit_dsc: train");
  torch::NoGradGuard no_grad;
  const int64_t n_c = options.n_c(), C = train.channels();

  // The k-means start shared with DEN: a low quantile of each point's reflectance, k-means++ on it in RGB.
  auto init = kmeans_start(train, options, "fit_dsc");
  torch::Tensor labels = init.labels.to(torch::kInt64);
  Data d = make_data(train);

  // F0 is fixed at options.f0() for every cluster: it only shows in (1 - i.h)^5, which is below 1e-4 for the
  // half angles of a photometric-stereo rig (i.h > 0.85 when lights are within ~60 degrees of the view) and
  // exactly 0 co-located, so the data cannot tell F0 from the scale of k_s (the fitted k_s F0 is what is
  // measured). Searching F0 would only pick noise and make k_s arbitrary.
  Params p;
  p.f0 = torch::full({n_c}, options.f0(), kF64);
  p.alpha = torch::full({n_c}, std::sqrt(kAlphaMin * kAlphaMax), kF64);
  p.ks = torch::zeros({n_c, C}, kF64);
  // Start: each cluster's mean diffuse estimate, no specular.
  auto counts = torch::bincount(labels, {}, n_c).to(torch::kFloat64).clamp_min(1.0).unsqueeze(1);
  p.kd = torch::zeros({n_c, C}, kF64).index_add_(0, labels, init.diffuse.to(torch::kFloat64)) / counts;

  auto record = [&](double mse) { return TracePoint{elapsed(), mse}; };
  std::vector<TracePoint> trace{record(training_mse(d, labels, p))};
  if (options.on_iteration()) options.on_iteration()(trace.back());

  std::string stop_reason = "converged";
  int64_t iterations = 0;
  double previous = trace.back().mse;
  Params best_p = p;
  torch::Tensor best_labels = labels;
  while (true) {
    Params q = p;
    q.kd = p.kd.clone();
    q.ks = p.ks.clone();
    q.alpha = p.alpha.clone();
    for (int64_t c = 0; c < n_c; ++c) {
      auto points = (labels == c).nonzero().squeeze(1);
      if (points.numel() == 0) continue;  // emptied by reassignment: keep its BRDF, it may win points back
      auto fit = fit_cluster(gather_cluster(d, points), options.f0(), C);
      q.kd[c].copy_(fit.kd);
      q.ks[c].copy_(fit.ks);
      q.alpha[c] = fit.alpha;
    }
    const double mse = training_mse(d, labels, q);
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
    if (!improved || std::abs(previous - mse) <= options.tolerance() * std::max(previous, 1e-300)) break;
    if (options.max_iterations() > 0 && iterations >= options.max_iterations()) {
      stop_reason = "iterations";
      break;
    }
    if (options.seconds() > 0 && elapsed() >= options.seconds()) {
      stop_reason = "seconds";
      break;
    }
    auto next = reassign(d, labels, q);
    if (torch::equal(next, labels)) break;  // converged: the refit would reproduce q
    previous = mse;
    p = q;
    labels = next;
  }

  auto fitted = std::make_unique<DscSvbrdf>(best_labels, best_p);
  fitted->trace = std::move(trace);
  fitted->stop_reason = stop_reason;
  fitted->iterations = iterations;
  return fitted;
}

std::unique_ptr<FittedSvbrdf> load_dsc(const std::map<std::string, torch::Tensor>& state) {
  auto get = [&](const char* name) { return state_entry(state, name, "load_dsc"); };
  auto labels = get("labels"), kd = get("kd"), ks = get("ks"), alpha = get("alpha"), f0 = get("f0");
  TORCH_CHECK(kd.dim() == 2 && kd.size(0) >= 1 && (kd.size(1) == 1 || kd.size(1) == 3),
              "load_dsc: field 'kd' must be [n_c, C] with C = 1 or 3, got ", shape_string(kd));
  const int64_t n_c = kd.size(0), C = kd.size(1);
  const std::string expected_nc = "[" + std::to_string(n_c) + "]";
  const std::string expected_kd = "[" + std::to_string(n_c) + ", " + std::to_string(C) + "]";
  TORCH_CHECK(ks.dim() == 2 && ks.size(0) == n_c && ks.size(1) == C, "load_dsc: field 'ks' must be ",
              expected_kd, " (as 'kd'), got ", shape_string(ks));
  TORCH_CHECK(alpha.dim() == 1 && alpha.size(0) == n_c, "load_dsc: field 'alpha' must be ", expected_nc,
              " (n_c of 'kd'), got ", shape_string(alpha));
  TORCH_CHECK(f0.dim() == 1 && f0.size(0) == n_c, "load_dsc: field 'f0' must be ", expected_nc,
              " (n_c of 'kd'), got ", shape_string(f0));
  TORCH_CHECK(labels.dim() == 1 && !labels.is_floating_point() && labels.scalar_type() != torch::kBool,
              "load_dsc: field 'labels' must be integer [n_p], got ", shape_string(labels), " ",
              labels.scalar_type());
  for (const auto& [name, t] : {std::pair<const char*, torch::Tensor>{"kd", kd}, {"ks", ks}, {"alpha", alpha},
                                {"f0", f0}})
    check_finite(t, (std::string("load_dsc: field '") + name + "'").c_str());
  Params p;
  p.kd = kd.to(torch::kFloat64).contiguous();
  p.ks = ks.to(torch::kFloat64).contiguous();
  p.alpha = alpha.to(torch::kFloat64).contiguous();
  p.f0 = f0.to(torch::kFloat64).contiguous();
  auto l = labels.to(torch::kInt64).contiguous();
  TORCH_CHECK(l.numel() == 0 || (l.min().item<int64_t>() >= 0 && l.max().item<int64_t>() < n_c),
              "load_dsc: field 'labels' must lie in [0, ", n_c, ")");
  TORCH_CHECK((p.kd >= 0).all().item<bool>() && (p.ks >= 0).all().item<bool>(),
              "load_dsc: fields 'kd' and 'ks' must be >= 0");
  TORCH_CHECK((p.alpha > 0).all().item<bool>(), "load_dsc: field 'alpha' must be > 0");
  return std::make_unique<DscSvbrdf>(l, p);
}

}  // namespace den
