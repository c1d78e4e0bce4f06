// `den bench epoch`: where a DEN epoch's time goes, and how far it is from this machine's bound.
//
// Epochs of den fit's training (its steps and optimiser: train/train_step.h) are run with a clock around each
// part of a step: the batch gather, DM, the encoder, RP, the loss, the backward pass, Adam and the projection.
// The machine is measured beside it: memory bandwidth (a triad over 3 x 256 MB), the peak FMA rate (independent
// AVX2 FMAs), the division rate (independent AVX2 divisions), and the GEMM rate at the encoder's own shapes. The
// bound of an epoch is the larger of: the training observations' bytes read once at that bandwidth; and the
// arithmetic on the cores' vector units, which the kernels and the encoder share one after the other: the
// kernels' multiplies and FMAs (counted per valid observation, basis and channel) at the peak FMA rate and their
// divisions at the measured division rate, plus the encoder's GEMMs at the measured GEMM rate (the better of one
// call and of two side by side on two threads). The epoch is reported as a multiple of it. This file is compiled
// with OpenMP: ATen's at::parallel_for is inline, and without OpenMP its loops (the triad, the FMA and division
// chains, the GEMM halves) run on one thread.
#include "commands.h"

#include <den/modules/den.h>
#include <den/train/app/fit_method.h>
#include <den/train/app/run.h>
#include <den/train/init.h>
#include <den/train/train_step.h>
#include <den/util/blas.h>

#include <ATen/Parallel.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <iostream>
#include <map>

#if defined(__x86_64__)
#include <immintrin.h>
#endif

namespace den::cli {
namespace {
using Clock = std::chrono::steady_clock;
#if defined(_OPENMP)
constexpr bool kOpenMp = true;   // the machine's loops below run on every intra-op thread
#else
constexpr bool kOpenMp = false;  // (built without OpenMP: they run on one, and the figures are one core's)
#endif
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

/// Best of 5 triads a = b + s c over float arrays of 64 M entries each: bytes moved (3 arrays) per second.
double memory_bandwidth() {
  const int64_t n = int64_t(64) << 20;
  auto a = torch::zeros({n}), b = torch::ones({n}), c = torch::ones({n});
  float* pa = a.data_ptr<float>();
  const float* pb = b.data_ptr<float>();
  const float* pc = c.data_ptr<float>();
  double best = 1e30;
  for (int r = 0; r < 5; ++r) {
    const auto t = Clock::now();
    at::parallel_for(0, n, 1 << 16, [&](int64_t begin, int64_t end) {
      for (int64_t i = begin; i < end; ++i) pa[i] = pb[i] + 0.5f * pc[i];
    });
    best = std::min(best, since(t));
  }
  return 3.0 * 4.0 * static_cast<double>(n) / best;
}

#if defined(__x86_64__)
/// Lane 0 of the sum of 10 chains' accumulators: what keeps a chain loop from being optimised away.
__attribute__((target("avx2,fma"))) float sum_of_chains(const __m256* acc) {
  float out[8];
  __m256 s = acc[0];
  for (int k = 1; k < 10; ++k) s = _mm256_add_ps(s, acc[k]);
  _mm256_storeu_ps(out, s);
  return out[0];
}

/// 10 independent 8-wide chains acc <- acc x + y, `iterations` steps each.
__attribute__((target("avx2,fma"))) double fma_loop_avx2(int64_t iterations) {
  __m256 acc[10];
  for (int k = 0; k < 10; ++k) acc[k] = _mm256_set1_ps(static_cast<float>(k));
  const __m256 x = _mm256_set1_ps(0.999999f), y = _mm256_set1_ps(1e-7f);
  for (int64_t i = 0; i < iterations; ++i)
    for (int k = 0; k < 10; ++k) acc[k] = _mm256_fmadd_ps(acc[k], x, y);
  return sum_of_chains(acc);
}

/// 10 independent 8-wide chains acc <- x / acc (they stay near 1), `iterations` steps each.
__attribute__((target("avx2,fma"))) double div_loop_avx2(int64_t iterations) {
  __m256 acc[10];
  for (int k = 0; k < 10; ++k) acc[k] = _mm256_set1_ps(1.0f + 0.01f * static_cast<float>(k));
  const __m256 x = _mm256_set1_ps(1.0000001f);
  for (int64_t i = 0; i < iterations; ++i)
    for (int k = 0; k < 10; ++k) acc[k] = _mm256_div_ps(x, acc[k]);
  return sum_of_chains(acc);
}

/// sum_of_chains for the 16-lane chains below.
__attribute__((target("avx512f"))) float sum_of_chains_avx512(const __m512* acc) {
  __m512 s = acc[0];
  for (int k = 1; k < 10; ++k) s = _mm512_add_ps(s, acc[k]);
  return _mm512_reduce_add_ps(s);
}

/// The same chains 16 lanes wide (AVX-512 F): the machine's widest vectors where it has them.
__attribute__((target("avx512f"))) double fma_loop_avx512(int64_t iterations) {
  __m512 acc[10];
  for (int k = 0; k < 10; ++k) acc[k] = _mm512_set1_ps(static_cast<float>(k));
  const __m512 x = _mm512_set1_ps(0.999999f), y = _mm512_set1_ps(1e-7f);
  for (int64_t i = 0; i < iterations; ++i)
    for (int k = 0; k < 10; ++k) acc[k] = _mm512_fmadd_ps(acc[k], x, y);
  return sum_of_chains_avx512(acc);
}

__attribute__((target("avx512f"))) double div_loop_avx512(int64_t iterations) {
  __m512 acc[10];
  for (int k = 0; k < 10; ++k) acc[k] = _mm512_set1_ps(1.0f + 0.01f * static_cast<float>(k));
  const __m512 x = _mm512_set1_ps(1.0000001f);
  for (int64_t i = 0; i < iterations; ++i)
    for (int k = 0; k < 10; ++k) acc[k] = _mm512_div_ps(x, acc[k]);
  return sum_of_chains_avx512(acc);
}
#endif

/// Operations per second of loop(iterations) (10 chains of `lanes` lanes) over the intra-op threads, one call
/// per thread, the best of 3.
template <typename Loop>
double chain_rate(const Loop& loop, int64_t iterations, int lanes = 8) {
  const int threads = at::get_num_threads();
  double best = 1e30, sink = 0;
  for (int r = 0; r < 3; ++r) {
    const auto t = Clock::now();
    at::parallel_for(0, threads, 1, [&](int64_t b, int64_t e) {
      for (int64_t k = b; k < e; ++k) sink += loop(iterations);
    });
    best = std::min(best, since(t));
  }
  if (sink == 1234.5) std::cerr << "";  // keep the loop
  return 10.0 * lanes * static_cast<double>(iterations) * threads / best;
}

/// Whether this CPU runs the AVX2 + FMA loops above.
bool has_avx2_fma() {
#if defined(__x86_64__)
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
  return false;
#endif
}

/// Whether this CPU runs the AVX-512 F loops above.
bool has_avx512() {
#if defined(__x86_64__)
  return __builtin_cpu_supports("avx512f");
#else
  return false;
#endif
}

/// Peak float multiply-adds per second over the intra-op threads (10 independent FMA chains each, 8 lanes wide
/// and, where the CPU has AVX-512, 16: the better of the two), or 0 without AVX2 and FMA.
double fma_rate() {
  double best = 0.0;
#if defined(__x86_64__)
  if (has_avx2_fma()) best = chain_rate(fma_loop_avx2, 20'000'000);
  if (has_avx512()) best = std::max(best, chain_rate(fma_loop_avx512, 20'000'000, 16));
#endif
  return best;
}

/// Float divisions per second over the intra-op threads (10 independent division chains each, 8 and, with
/// AVX-512, 16 lanes wide: the better), or 0 without AVX2. The kernels divide once per observation, basis and
/// colour (the shadowing ratio).
double division_rate() {
  double best = 0.0;
#if defined(__x86_64__)
  if (has_avx2_fma()) best = chain_rate(div_loop_avx2, 2'000'000);
  if (has_avx512()) best = std::max(best, chain_rate(div_loop_avx512, 2'000'000, 16));
#endif
  return best;
}

/// Float multiply-adds per second of the encoder's GEMMs at `rows` x its widths (forward shapes). `halves`:
/// each GEMM split by rows into two calls run side by side on two intra-op threads, as a second core would
/// serve it (OpenBLAS itself runs one thread in den: den/util/blas.h).
double gemm_rate(int64_t rows, int64_t n_c, bool halves) {
  static constexpr int64_t kWidths[] = {1, 2, 4, 8, 16, 8, 4, 2, 1};
  std::vector<torch::Tensor> x, w, y;
  double macs = 0;
  for (size_t k = 0; k + 1 < std::size(kWidths); ++k) {
    x.push_back(torch::rand({rows, kWidths[k] * n_c}));
    w.push_back(torch::rand({kWidths[k + 1] * n_c, kWidths[k] * n_c}));
    y.push_back(torch::empty({rows, kWidths[k + 1] * n_c}));
    macs += static_cast<double>(rows * kWidths[k] * kWidths[k + 1]) * n_c * n_c;
  }
  const int64_t half = rows / 2;
  double best = 1e30;
  for (int r = 0; r < 20; ++r) {
    const auto t = Clock::now();
    for (size_t k = 0; k < x.size(); ++k) {
      if (!halves) {
        torch::mm_out(y[k], x[k], w[k].t());
        continue;
      }
      at::parallel_for(0, 2, 1, [&](int64_t b, int64_t e) {
        for (int64_t h = b; h < e; ++h) {
          const int64_t begin = h * half, n = h == 0 ? half : rows - half;
          auto out = y[k].narrow(0, begin, n);
          torch::mm_out(out, x[k].narrow(0, begin, n), w[k].t());
        }
      });
    }
    best = std::min(best, since(t));
  }
  return macs / best;
}

int64_t bytes_of(const torch::Tensor& t) { return t.defined() ? t.numel() * static_cast<int64_t>(t.element_size()) : 0; }

/// Bytes of what an epoch reads: every per-observation tensor of the training set, once.
int64_t observation_bytes(const PreparedObservations& p) {
  const auto& t = p.terms;
  return bytes_of(p.target) + bytes_of(p.radiance) + bytes_of(p.rho_obs) + bytes_of(p.dm_weight) + bytes_of(p.mask) +
         bytes_of(t.h.index) + bytes_of(t.h.weight) + bytes_of(t.i.index) + bytes_of(t.i.weight) +
         bytes_of(t.o.index) + bytes_of(t.o.weight) + bytes_of(t.schlick) + bytes_of(t.inv_cos) + bytes_of(t.cos_h);
}

struct EpochArgs {
  std::string data;
  int64_t epochs = 3;
};

/// Seconds of each epoch of fit()'s steps (train/train_step.h) on `train`, and the mean seconds per part of a step
/// over the epochs after the first (which warms caches and the allocator).
struct EpochTimes {
  std::vector<double> epochs;
  std::map<std::string, double> parts;
};

EpochTimes time_epochs(Den& model, const PreparedObservations& train, const TrainerOptions& to, int64_t epochs) {
  auto adam = make_optimiser(model, to, basis_learning_rate(model, to));
  auto gen = at::detail::createCPUGenerator(to.seed());
  EpochTimes times;
  const int64_t n_p = train.n_p(), bs = to.batch_size();
  for (int64_t e = 0; e < epochs; ++e) {
    std::map<std::string, double> this_epoch;
    const auto epoch_start = Clock::now();
    auto order = torch::randperm(n_p, gen, torch::kInt64);
    for (int64_t s = 0; s < n_p; s += bs) {
      auto t = Clock::now();
      auto lap = [&](const char* name) {
        this_epoch[name] += since(t);
        t = Clock::now();
      };
      auto batch = train.select(order.narrow(0, s, std::min(bs, n_p - s)));
      lap("gather");
      train_step(model, *adam, batch, to, gen, lap);
    }
    times.epochs.push_back(since(epoch_start));
    if (e > 0 || epochs == 1)
      for (const auto& [k, v] : this_epoch) times.parts[k] += v / std::max<int64_t>(1, epochs - 1);
  }
  return times;
}

/// The epoch's bound on this machine (see the top of this file): the machine's rates and what an epoch of
/// `train` needs of them, with n_c bases and the light hold-out `p_hidden`.
nlohmann::json epoch_bound(const PreparedObservations& train, int64_t n_c, int64_t batch_size, double p_hidden) {
  const bool avx2 = has_avx2_fma();
  const double bandwidth = memory_bandwidth(), fma = fma_rate(), gemm = gemm_rate(batch_size, n_c, false);
  const double gemm_halves = gemm_rate(batch_size, n_c, true), divisions_per_s = division_rate();
  const double bytes = static_cast<double>(observation_bytes(train));
  const double valid = train.mask.sum().item<double>();
  const double entries = valid * static_cast<double>(n_c * train.channels());  // (observation, basis, colour)
  // The kernels' arithmetic per valid observation, basis and colour, as the stable form of docs/design.md 3
  // needs it (modules/detail/basis_kernel.h), counting multiplies and FMAs only: additions and subtractions can
  // issue beside them on their own pipes, and what is constant over a batch (k_s^2 / 4, 1 - F0, k_d / pi) is
  // left out. Each observation is evaluated once: by DM if seen, or by RP fused with the loss if hidden.
  //   basis value: Lambda(i) and Lambda(o) interpolated (2 FMAs), their product (1), the Schlick factor (1 FMA)
  //   and its product (1), the NDF interpolated and scaled onto k_d / pi (2 FMAs): 7, and one division (the
  //   shadowing ratio k_s^2 / (4 Lambda(i) Lambda(o)));
  //   DM, seen: + the squared difference (1 FMA): 8;
  //   RP + loss, hidden: + the z-weighted sum, z's gradient, e = g z, e W1 (4), the two NDF samples' and k_d's
  //   gradients (3 FMAs): 14.
  const double kernel_ops = ((1.0 - p_hidden) * 8.0 + p_hidden * 14.0) * entries, kernel_divisions = entries;
  // The encoder: forward, and backward twice its cost (the gradients of the inputs and of the weights).
  static constexpr int64_t kWidths[] = {1, 2, 4, 8, 16, 8, 4, 2, 1};
  double per_point = 0;
  for (size_t k = 0; k + 1 < std::size(kWidths); ++k) per_point += static_cast<double>(kWidths[k] * kWidths[k + 1]);
  const double encoder_macs = 3.0 * per_point * static_cast<double>(n_c * n_c * train.n_p());
  // The GEMMs at the better of one call and two side by side (the encoder runs its rows in blocks on the intra-op
  // threads: modules/encoder_function.h).
  const double t_bytes = bytes / bandwidth, t_gemm = encoder_macs / std::max(gemm, gemm_halves);
  const double t_fma = avx2 ? kernel_ops / fma : 0.0, t_div = divisions_per_s > 0 ? kernel_divisions / divisions_per_s : 0.0;
  const double t_kernels = t_fma + t_div;
  // The bound: the kernels and the GEMMs both run on the two cores' vector units, one after the other within a
  // batch (DM, the encoder, RP, the encoder's backward), so their times add; the observations' bytes can stream
  // while they compute, so they bound apart.
  const double bound = std::max(t_bytes, t_kernels + t_gemm);
  return {{"machine", {{"memory_bandwidth_gb_s", bandwidth / 1e9}, {"fma_gmacs", fma / 1e9}, {"fma_avx2", avx2},
                       {"fma_avx512", has_avx512()}, {"division_g_s", divisions_per_s / 1e9},
                       {"encoder_gemm_gmacs", gemm / 1e9}, {"encoder_gemm_two_halves_gmacs", gemm_halves / 1e9}}},
          {"bound", {{"observation_bytes", bytes}, {"bytes_s", t_bytes}, {"kernel_entries", entries},
                     {"kernel_fma_ops", kernel_ops}, {"kernel_fma_s", t_fma}, {"kernel_divisions", kernel_divisions},
                     {"kernel_division_s", t_div}, {"kernel_s", t_kernels}, {"encoder_macs", encoder_macs},
                     {"encoder_gemm_s", t_gemm}, {"bound_s", bound}}}};
}

void run_epoch_bench(const EpochArgs& a, const GlobalOptions& global) {
  apply_threads(global);
  const RunOptions defaults = RunOptions().data(a.data);
  const auto pc = load_prepared_capture(defaults);
  const auto train = training_layout(pc.split.prep_train);  // what the trainer's batches gather
  const auto& to = defaults.trainer();
  const int64_t n_c = pc.capture.z_true.defined() ? pc.capture.z_true.size(1) : 9;
  auto model = make_model(n_c, pc.capture, to.seed(), /*exact_shadowing=*/false, torch::kFloat32);
  model->set_basis(initialise_basis(pc.split.prep_train, n_c, pc.capture.f0, InitOptions().seed(to.seed())).B);
  const auto times = time_epochs(model, train, to, a.epochs);
  std::vector<double> later(times.epochs.begin() + (a.epochs > 1 ? 1 : 0), times.epochs.end());
  std::sort(later.begin(), later.end());
  const double epoch = later[later.size() / 2];
  nlohmann::json parts;
  double parts_sum = 0;
  for (const auto& [k, v] : times.parts) parts[k + "_s"] = v, parts_sum += v;
  auto out = epoch_bound(train, n_c, to.batch_size(), to.light_holdout());
  out.update({{"data", pc.capture.name}, {"threads", at::get_num_threads()}, {"machine_loops_parallel", kOpenMp},
              {"blas_core", blas_core()}, {"n_points", train.n_p()}, {"n_images", train.m()}, {"n_c", n_c},
              {"batch_size", to.batch_size()}, {"epoch_s", epoch}, {"epochs_s", times.epochs}, {"parts", parts},
              {"parts_sum_s", parts_sum}, {"epoch_over_bound", epoch / out["bound"]["bound_s"].get<double>()}});
  std::cout << out.dump() << std::endl;
}
}  // namespace

void add_epoch_bench(CLI::App& bench, const GlobalOptions& global) {
  auto a = std::make_shared<EpochArgs>();
  auto* cmd = bench.add_subcommand("epoch", "Where a DEN epoch's time goes, against this machine's bound");
  cmd->add_option("--data", a->data, "DiLiGenT folder or scene.json (default: the built-in synthetic capture)");
  cmd->add_option("--epochs", a->epochs, "epochs to time (the first is a warm-up)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->callback([a, &global] { run_epoch_bench(*a, global); });
}

}  // namespace den::cli
