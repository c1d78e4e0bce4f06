// `den bench ...`: performance measurements. Each measurement is a sub-subcommand of `bench`, added by its own
// add_*_bench function: `backward` here, the others in their own files (bench_*.cpp).
//
// `den bench backward`: forward + backward of the RP and DM layers, explicit backward (the custom autograd
// Functions) against autograd through the plain-tensor reference of the same forward (docs/design.md 4), on the same
// inputs with the same threads. Time is the median of --repeats runs after one warm-up; memory is the peak of live
// tensor storage above the level before the run (den::MemoryTracker; storage only, see den/util/memory.h).
#include "commands.h"

#include <den/brdf/microfacet.h>
#include <den/brdf/ndf_table.h>
#include <den/data/observations.h>
#include <den/util/memory.h>
#include <den/modules/distance_measure_function.h>
#include <den/modules/reprojection_function.h>

#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

namespace den::cli {
namespace {

constexpr double kBytesPerMb = 1024.0 * 1024.0;

struct BackwardBenchOptions {
  bool json = false;
  std::vector<int64_t> batches{512, 2048, 8192};
  int64_t images = 96;
  int64_t n_c = 9;
  int repeats = 3;
  std::string dtype = "float32";
};

/// One layer's inputs at one batch size: DiLiGenT-like geometry (orthographic view o = (0, 0, 1), directional
/// lights within 60 degrees of it, L = 1) over random normals, and pixels rendered from a random SVBRDF so that
/// rho_obs and the RP target have realistic magnitudes.
struct BenchInputs {
  PreparedObservations prep;
  torch::Tensor B;      ///< [n_s + 1, n_c, 3], requires grad
  TabulatedSvbrdf model;  ///< over B
  torch::Tensor z;      ///< [n_p, n_c], requires grad
  torch::Tensor f0;     ///< [n_c]
  torch::Tensor probe;  ///< [n_p, n_c]: the DM loss is sum(d * probe)
};

/// Random positive tables: per basis and colour a Beckmann lobe of random roughness and scale with 10 %
/// multiplicative noise (floored above 0), and k_d in [0, 1].
torch::Tensor random_basis(int64_t n_s, int64_t n_c, int64_t C) {
  auto B = torch::empty({n_s + 1, n_c, C}, torch::kFloat64);
  for (int64_t c = 0; c < n_c; ++c) {
    for (int64_t col = 0; col < C; ++col) {
      const double alpha = 0.05 + 0.45 * torch::rand({1}, torch::kFloat64).item<double>();
      const double scale = 0.1 + 0.9 * torch::rand({1}, torch::kFloat64).item<double>();
      auto D = scale * tabulate_ndf(n_s, [&](const torch::Tensor& th) { return beckmann_ndf(th, alpha); });
      D = (D * (1.0 + 0.1 * torch::randn({n_s}, torch::kFloat64))).clamp_min(1e-3);
      B.select(1, c).select(1, col).narrow(0, 0, n_s).copy_(D);
    }
  }
  B.select(0, n_s).copy_(torch::rand({n_c, C}, torch::kFloat64));
  return B;
}

BenchInputs make_inputs(int64_t n_p, int64_t m, int64_t n_c, torch::ScalarType dtype, uint64_t seed) {
  torch::manual_seed(seed);
  const auto f64 = torch::kFloat64;
  const int64_t C = 3;
  const BrdfOptions options;
  // Normals uniform on the upper hemisphere (n_z uniform in [0, 1)); lights uniform in the 60-degree cone.
  auto uniform_cone = [&](int64_t k, double min_cos) {
    auto cz = min_cos + (1.0 - min_cos) * torch::rand({k}, f64);
    auto phi = 2.0 * M_PI * torch::rand({k}, f64);
    auto sz = (1.0 - cz * cz).clamp_min(0.0).sqrt();
    return torch::stack({sz * phi.cos(), sz * phi.sin(), cz}, 1);  // [k, 3]
  };
  auto n = uniform_cone(n_p, 0.0);
  auto l = uniform_cone(m, 0.5);
  auto o = torch::tensor({0.0, 0.0, 1.0}, f64);
  auto h = l + o;
  h = h / h.norm(2, 1, true);
  auto cos_i = n.matmul(l.t());                      // [n_p, m]
  auto cos_o = n.select(1, 2).unsqueeze(1).expand({n_p, m});
  auto cos_h = n.matmul(h.t());
  auto cos_ih = (l * h).sum(1).unsqueeze(0).expand({n_p, m});
  Observations obs;
  obs.P = torch::stack({cos_i, cos_o, cos_h, cos_ih}, 2).to(dtype).contiguous();
  obs.M = (cos_i > 0) & (cos_o > 0);
  obs.L = torch::ones({n_p, m, C}, dtype);
  obs.I = torch::zeros({n_p, m, C}, dtype);

  BenchInputs in;
  in.f0 = (0.02 + 0.08 * torch::rand({n_c}, f64)).to(dtype);
  {
    // Pixels: a different random SVBRDF rendered through the reference, with 2 % noise.
    torch::NoGradGuard no_grad;
    auto geometry = prepare(obs, options, "bench");
    auto B_true = random_basis(options.n_s(), n_c, C).to(dtype);
    auto z_true = torch::softmax(3.0 * torch::randn({n_p, n_c}, f64), 1).to(dtype);
    auto I = render(z_true, eval_bases(TabulatedSvbrdf(B_true, in.f0, options), geometry.terms), geometry.radiance);
    obs.I = (I * (1.0 + 0.02 * torch::randn_like(I))).clamp_min(0.0).contiguous();
  }
  in.prep = prepare(obs, options, "bench");
  in.B = random_basis(options.n_s(), n_c, C).to(dtype).requires_grad_(true);
  in.model = TabulatedSvbrdf(in.B, in.f0, options);
  in.z = torch::softmax(torch::randn({n_p, n_c}, f64), 1).to(dtype).requires_grad_(true);
  in.probe = torch::rand({n_p, n_c}, f64).to(dtype);
  return in;
}

/// One forward + loss + backward; returns the requested gradients.
using Step = std::function<std::vector<torch::Tensor>()>;

struct Measurement {
  double seconds = 0;   ///< median over the repeats
  double peak_mb = 0;   ///< largest over the repeats
  std::vector<torch::Tensor> grads;  ///< of the last run
};

Measurement measure(const Step& step, int repeats, MemoryTracker& tracker) {
  using clock = std::chrono::steady_clock;
  // Warm-up: thread-pool start, first-touch page faults of fresh buffers, lazily built caches.
  (void)step();
  Measurement out;
  std::vector<double> times;
  int64_t peak = 0;
  for (int r = 0; r < repeats; ++r) {
    out.grads.clear();  // the previous run's gradients are freed before the new window opens
    tracker.reset_peak();
    const int64_t base = tracker.current_bytes();
    const auto t0 = clock::now();
    out.grads = step();
    const auto t1 = clock::now();
    peak = std::max(peak, tracker.peak_bytes() - base);
    times.push_back(std::chrono::duration<double>(t1 - t0).count());
  }
  std::sort(times.begin(), times.end());
  const size_t k = times.size();
  out.seconds = k % 2 == 1 ? times[k / 2] : 0.5 * (times[k / 2 - 1] + times[k / 2]);
  out.peak_mb = static_cast<double>(peak) / kBytesPerMb;
  return out;
}

/// Largest over the gradients of max |manual - autograd| / max |autograd|: a norm-wise relative error, which
/// stays meaningful where single entries are near zero.
double gradient_rel_error(const std::vector<torch::Tensor>& manual, const std::vector<torch::Tensor>& reference) {
  TORCH_CHECK(manual.size() == reference.size(), "gradient_rel_error: manual has ", manual.size(),
              " gradients, reference ", reference.size());
  double worst = 0;
  for (size_t k = 0; k < manual.size(); ++k) {
    TORCH_CHECK(manual[k].defined() && reference[k].defined(), "gradient_rel_error: gradient ", k, " is undefined");
    auto a = manual[k].to(torch::kFloat64), b = reference[k].to(torch::kFloat64);
    const double scale = std::max(b.abs().max().item<double>(), 1e-300);
    worst = std::max(worst, (a - b).abs().max().item<double>() / scale);
  }
  return worst;
}

struct Comparison {
  int64_t n_p = 0;
  std::string layer;
  double manual_s = 0, autograd_s = 0, manual_peak_mb = 0, autograd_peak_mb = 0, grad_rel_err = 0;
  double speedup() const { return autograd_s / manual_s; }
};

Comparison compare(const std::string& layer, int64_t n_p, const Step& manual, const Step& autograd, int repeats,
                   MemoryTracker& tracker) {
  auto m = measure(manual, repeats, tracker);
  auto a = measure(autograd, repeats, tracker);
  Comparison c;
  c.n_p = n_p;
  c.layer = layer;
  c.manual_s = m.seconds;
  c.autograd_s = a.seconds;
  c.manual_peak_mb = m.peak_mb;
  c.autograd_peak_mb = a.peak_mb;
  c.grad_rel_err = gradient_rel_error(m.grads, a.grads);
  return c;
}

nlohmann::json five_keys(double manual_s, double autograd_s, double manual_mb, double autograd_mb) {
  return {{"manual_s", manual_s},
          {"autograd_s", autograd_s},
          {"speedup", autograd_s / manual_s},
          {"manual_peak_mb", manual_mb},
          {"autograd_peak_mb", autograd_mb}};
}

void print_row(const Comparison& c) {
  std::fprintf(stderr, "  %6lld  %-17s %10.4f  %12.4f  %7.2fx  %11.1f  %13.1f  %9.3f  %12.2e\n",
               static_cast<long long>(c.n_p), c.layer.c_str(), c.manual_s, c.autograd_s, c.speedup(),
               c.manual_peak_mb, c.autograd_peak_mb, c.manual_peak_mb / c.autograd_peak_mb, c.grad_rel_err);
}

void check_backward_options(const BackwardBenchOptions& opt) {
  TORCH_CHECK(!opt.batches.empty(), "--batches: expected at least one batch size");
  for (auto b : opt.batches) TORCH_CHECK(b > 0, "--batches: batch sizes must be positive, got ", b);
  TORCH_CHECK(opt.images > 0, "--images must be positive, got ", opt.images);
  TORCH_CHECK(opt.n_c > 0, "--nc must be positive, got ", opt.n_c);
  TORCH_CHECK(opt.repeats > 0, "--repeats must be positive, got ", opt.repeats);
}

/// RP and DM at one batch size, explicit backward against autograd, each row printed as it is measured.
void compare_layers(const BackwardBenchOptions& opt, int64_t n_p, torch::ScalarType dtype, MemoryTracker& tracker,
                    std::vector<Comparison>& rows) {
  auto in = make_inputs(n_p, opt.images, opt.n_c, dtype, 1000 + static_cast<uint64_t>(n_p));
  const auto& p = in.prep;
  Step rp_manual = [&] {
    auto out = reprojection(in.z, in.model, p);
    auto loss = (out - p.target).pow(2).mean();
    return torch::autograd::grad({loss}, {in.z, in.B});
  };
  Step rp_autograd = [&] {
    auto out = render(in.z, eval_bases(in.model, p.terms, ShadowMode::Held), p.radiance);
    auto loss = (out - p.target).pow(2).mean();
    return torch::autograd::grad({loss}, {in.z, in.B});
  };
  Step dm_manual = [&] {
    auto d = distance_measure_layer(in.model, p);
    return torch::autograd::grad({(d * in.probe).sum()}, {in.B});
  };
  Step dm_autograd = [&] {
    auto d = distance_measure(eval_bases(in.model, p.terms, ShadowMode::Held), p.rho_obs, p.dm_weight);
    return torch::autograd::grad({(d * in.probe).sum()}, {in.B});
  };
  rows.push_back(compare("reprojection", n_p, rp_manual, rp_autograd, opt.repeats, tracker));
  print_row(rows.back());
  rows.push_back(compare("distance_measure", n_p, dm_manual, dm_autograd, opt.repeats, tracker));
  print_row(rows.back());
}

/// The largest batch's figures: RP + DM times summed, peaks the larger of the two layers'.
struct BackwardTotals {
  const Comparison* rp = nullptr;
  const Comparison* dm = nullptr;
  double manual_s = 0, autograd_s = 0, manual_mb = 0, autograd_mb = 0, worst_err = 0;
};

BackwardTotals totals_at(const std::vector<Comparison>& rows, int64_t largest) {
  BackwardTotals t;
  for (const auto& r : rows) {
    if (r.n_p != largest) continue;
    (r.layer == "reprojection" ? t.rp : t.dm) = &r;
  }
  t.manual_s = t.rp->manual_s + t.dm->manual_s, t.autograd_s = t.rp->autograd_s + t.dm->autograd_s;
  t.manual_mb = std::max(t.rp->manual_peak_mb, t.dm->manual_peak_mb);
  t.autograd_mb = std::max(t.rp->autograd_peak_mb, t.dm->autograd_peak_mb);
  for (const auto& r : rows) t.worst_err = std::max(t.worst_err, r.grad_rel_err);
  return t;
}

nlohmann::json backward_json(const BackwardBenchOptions& opt, const std::vector<Comparison>& rows,
                             const BackwardTotals& t, int64_t largest, bool agree) {
  nlohmann::json j = five_keys(t.manual_s, t.autograd_s, t.manual_mb, t.autograd_mb);
  j["threads"] = at::get_num_threads();
  j["dtype"] = opt.dtype;
  j["n_images"] = opt.images;
  j["n_c"] = opt.n_c;
  j["n_s"] = BrdfOptions().n_s();
  j["repeats"] = opt.repeats;
  j["largest_batch"] = largest;
  j["grad_rel_err"] = t.worst_err;
  j["grads_agree"] = agree;
  const auto& rp = *t.rp;
  const auto& dm = *t.dm;
  j["layers"] = {{"reprojection", five_keys(rp.manual_s, rp.autograd_s, rp.manual_peak_mb, rp.autograd_peak_mb)},
                 {"distance_measure", five_keys(dm.manual_s, dm.autograd_s, dm.manual_peak_mb, dm.autograd_peak_mb)}};
  auto batches = nlohmann::json::array();
  for (const auto& r : rows) {
    auto b = five_keys(r.manual_s, r.autograd_s, r.manual_peak_mb, r.autograd_peak_mb);
    b["n_p"] = r.n_p;
    b["layer"] = r.layer;
    b["grad_rel_err"] = r.grad_rel_err;
    batches.push_back(b);
  }
  j["batches"] = batches;
  return j;
}

void run_backward_bench(const BackwardBenchOptions& opt, const GlobalOptions& global) {
  apply_threads(global);
  check_backward_options(opt);
  const auto dtype = opt.dtype == "float64" ? torch::kFloat64 : torch::kFloat32;
  // float32 sums over n_p m terms in a different order on the two paths; float64 agrees to rounding.
  const double tolerance = dtype == torch::kFloat64 ? 1e-9 : 1e-3;
  const int64_t largest = *std::max_element(opt.batches.begin(), opt.batches.end());

  MemoryTracker tracker;
  std::vector<Comparison> rows;
  std::fprintf(stderr,
               "bench backward: %d threads, %s, m = %lld images, n_c = %lld, C = 3, n_s = %lld; median of %d runs "
               "after a warm-up; peak = tensor storage above the level before the run (1 MB = 2^20 bytes)\n",
               at::get_num_threads(), opt.dtype.c_str(), static_cast<long long>(opt.images),
               static_cast<long long>(opt.n_c), static_cast<long long>(BrdfOptions().n_s()), opt.repeats);
  std::fprintf(stderr, "  %6s  %-17s %10s  %12s  %8s  %11s  %13s  %9s  %12s\n", "n_p", "layer", "manual[s]",
               "autograd[s]", "speedup", "manual[MB]", "autograd[MB]", "mem ratio", "grad rel err");
  for (auto n_p : opt.batches) compare_layers(opt, n_p, dtype, tracker, rows);

  const auto t = totals_at(rows, largest);
  std::fprintf(stderr, "  %6lld  %-17s %10.4f  %12.4f  %7.2fx  %11.1f  %13.1f  %9.3f  %12.2e\n",
               static_cast<long long>(largest), "RP + DM", t.manual_s, t.autograd_s, t.autograd_s / t.manual_s,
               t.manual_mb, t.autograd_mb, t.manual_mb / t.autograd_mb,
               std::max(t.rp->grad_rel_err, t.dm->grad_rel_err));
  const bool agree = t.worst_err <= tolerance;
  std::fprintf(stderr, "gradients: manual vs autograd max relative error %.3e (tolerance %.0e): %s\n", t.worst_err,
               tolerance, agree ? "agree" : "DISAGREE");
  if (opt.json) std::cout << backward_json(opt, rows, t, largest, agree).dump() << std::endl;
}

void add_backward_bench(CLI::App& bench, const GlobalOptions& global) {
  auto opt = std::make_shared<BackwardBenchOptions>();
  auto* cmd = bench.add_subcommand(
      "backward", "Forward + backward of the RP and DM layers: explicit backward against autograd through the "
                  "plain-tensor reference (time and peak tensor memory)");
  add_json_flag(*cmd, opt->json);
  cmd->add_option("--batches", opt->batches, "batch sizes n_p (surface points), comma-separated")->delimiter(',');
  cmd->add_option("--images", opt->images, "images m per point");
  cmd->add_option("--nc", opt->n_c, "number of basis BRDFs n_c");
  cmd->add_option("--repeats", opt->repeats, "timed runs after one warm-up (the median is reported)");
  cmd->add_option("--dtype", opt->dtype, "float32 or float64")->check(CLI::IsMember({"float32", "float64"}));
  cmd->callback([opt, &global] { run_backward_bench(*opt, global); });
}

}  // namespace

void add_bench_command(CLI::App& app, const GlobalOptions& global) {
  auto* bench = app.add_subcommand("bench", "Performance measurements");
  bench->require_subcommand(1);
  add_backward_bench(*bench, global);
  add_convergence_bench(*bench, global);
  add_trade_bench(*bench, global);
  add_normal_noise_bench(*bench, global);
  add_gather_bench(*bench, global);
  add_envmap_bench(*bench, global);
  add_relight_bench(*bench, global);
  add_shadows_bench(*bench, global);
  add_frontier_bench(*bench, global);
  add_epoch_bench(*bench, global);
  // Both print their JSON result already; --json is accepted on them as on every bench.
  for (const char* name : {"frontier", "epoch"}) {
    auto* sub = bench->get_subcommand(name);
    if (sub->get_option_no_throw("--json") == nullptr) add_json_flag(*sub);
  }
  add_scale_bench(*bench, global);
}

}  // namespace den::cli
