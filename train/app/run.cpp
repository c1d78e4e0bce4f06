#include <den/train/app/run.h>

#include <den/io/folder_lock.h>
#include <den/modules/kernel_isa.h>
#include <den/util/blas.h>
#include <den/util/interrupt.h>

#include <den/export/gltf_writer.h>
#include <den/io/files.h>
#include <den/train/app/metrics.h>
#include <den/train/app/outputs.h>
#include <den/train/app/faulty_images.h>
#include <den/train/app/io_start.h>
#include <den/train/app/progress.h>
#include <den/train/app/shadow_refine.h>
#include <den/train/app/term_select.h>
#include <den/train/baselines/acls.h>
#include <den/train/baselines/dsc.h>
#include <den/train/baselines/io.h>
#include <den/train/checkpoint.h>
#include <den/train/refine_weights.h>
#include <den/train/tabulated_fit.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <sstream>

namespace den {
namespace fs = std::filesystem;
namespace {

/// Wall time of a run's phases, for metrics.json's "timings" (seconds, in the order they ran).
class PhaseClock {
 public:
  explicit PhaseClock(nlohmann::json& timings) : timings_(timings) {}
  /// The time since the last mark (or construction) is `phase`'s.
  void mark(const std::string& phase) {
    const auto now = std::chrono::steady_clock::now();
    timings_[phase + "_s"] = std::chrono::duration<double>(now - last_).count();
    last_ = now;
  }
  /// Seconds since construction.
  double total() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

 private:
  nlohmann::json& timings_;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now(), last_ = start_;
};

bool is_den(const std::string& method) { return method == "den" || method == "rden"; }

const char* dtype_name(torch::ScalarType t) { return t == torch::kFloat64 ? "float64" : "float32"; }

/// The capture transformed as the options say (all but loading it).
Capture adjust_capture(Capture capture, torch::ScalarType dtype, double noise_deg, bool general, uint64_t seed) {
  TORCH_CHECK(dtype == torch::kFloat32 || dtype == torch::kFloat64, "den fit: dtype must be float32 or float64");
  if (capture.obs.I.scalar_type() != dtype) capture = with_dtype(capture, dtype);
  if (noise_deg > 0) capture = perturb_normals(capture, noise_deg, seed);
  if (general) capture = expand_colocated(capture);
  return capture;
}

/// The faulty images left out of both splits (capture indices).
nlohmann::json excluded_images(const RunOptions& o, const PreparedCapture& pc) {
  auto excluded = nlohmann::json::array();
  if (!o.keep_faulty_images() && pc.report.contains("faulty_images"))
    for (const auto& f : pc.report["faulty_images"]["images"]) excluded.push_back(f["index"]);
  return excluded;
}

nlohmann::json model_json(const RunOptions& o, const PreparedCapture& pc, const std::string& method, int64_t n_c) {
  const auto& c = pc.capture;
  const auto& b = c.brdf;
  const auto excluded = excluded_images(o, pc);
  return {{"data", o.data()},      {"method", method},        {"n_c", n_c},
          {"channels", c.obs.channels()},
          {"n_s", b.n_s()},        {"n_t", b.n_t()},          {"shadowing", b.shadowing()},
          {"fresnel", b.fresnel()}, {"colocated", b.colocated()}, {"f0", c.f0},
          {"test_stride", o.test_stride()}, {"drop_first", o.drop_first()}, {"seed", o.trainer().seed()},
          {"dtype", dtype_name(o.dtype())}, {"exact_shadowing", o.exact_shadowing()},
          {"normal_noise_deg", o.normal_noise_deg()}, {"general_model", o.general_model()},
          {"texture_size", o.texture_size()}, {"visibility", o.visibility()},
          {"test_split", o.test_split()}, {"excluded_images", excluded},
          {"shadow_horizons", pc.shadow_horizons.elevation.defined()}};
}

Den make_model(int64_t n_c, const Capture& c, uint64_t seed, bool exact_shadowing, torch::ScalarType dtype) {
  torch::manual_seed(seed);  // the encoder's Glorot initialisation
  Den model(TabulatedSvbrdf::neutral(n_c, c.obs.channels(), c.brdf, c.f0),
            DenOptions().reprojection(ReProjectionOptions().exact_shadowing(exact_shadowing)));
  model->to(dtype);
  return model;
}

/// z [n_p, n_c] of every point, from its training observations.
torch::Tensor encode_all(Den& model, const PreparedObservations& train) {
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> parts;
  for (int64_t s = 0; s < train.n_p(); s += 4096) {
    auto idx = torch::arange(s, std::min(train.n_p(), s + 4096), torch::kInt64);
    parts.push_back(model->encode(train.select(idx)));
  }
  return torch::cat(parts);
}

/// DEN's result as a fit: z from the encoder on the training observations, over a snapshot of its model.
std::unique_ptr<FittedSvbrdf> den_result(const std::string& method, Den& model, const CaptureSplit& s) {
  return make_tabulated_fit(method, encode_all(model, s.prep_train), model->svbrdf());
}

struct Fitted {
  std::unique_ptr<FittedSvbrdf> fit;
  nlohmann::json run;  // how the fit went
};

/// What a rank of a data-parallel fit trains on: its shard of the training points (all of them in one process),
/// with the hash of all of them, so that a run resumes under any world size.
struct TrainingShard {
  DataParallel parallel;
  PreparedObservations own;  // this rank's points (a data-parallel fit only)
  const PreparedObservations& data(const CaptureSplit& s) const { return parallel.distributed() ? own : s.prep_train; }
};

TrainingShard training_shard(const RunOptions& o, const CaptureSplit& split, bool with_hash = true) {
  TrainingShard t;
  t.parallel.communicator = o.communicator();
  if (with_hash) t.parallel.data_hash = hash_observations(split.prep_train);  // what a DEN checkpoint resumes by
  const auto& comm = o.communicator();
  if (comm.distributed()) {
    t.parallel.shard = PointShard::of(split.prep_train.n_p(), comm.rank(), comm.world_size());
    t.own = split.prep_train.select(t.parallel.shard.indices());
  }
  return t;
}

/// den fit's closing exact step on DEN's result (train/refine_weights.h): each point's weights under the bases
/// DEN learnt, kept only where a validation split of the training images shows it predicts them better; an
/// adopted refinement adds a point to the trace.
void refine_den_fit(const RunOptions& o, const CaptureSplit& split, Fitted& f, std::vector<TracePoint>& trace,
                    const PhaseClock& clock) {
  // The step's time: what the fit's budget leaves (the step refuses a full pass it estimates past it).
  const double budget = o.trainer().seconds();
  const auto ro = RefineWeightsOptions().seconds(budget > 0 ? std::max(1e-3, budget - clock.total()) : 0.0);
  const auto bases = *tabulated_model(*f.fit);
  const auto weights = refine_weights(split.prep_train, bases, f.fit->weights(), ro);
  f.run["refine_weights"] = weights.report(ro.ridges());
  if (!weights.adopted) return;
  f.fit = make_tabulated_fit(o.method(), weights.z, bases);
  if (weights.train_mse >= 0) trace.push_back({clock.total(), weights.train_mse});  // (unmeasured when partial)
}

/// RunOptions::io_start auto's split: the weights' refinement's (every 4th training image validates).
const int64_t kIoValidationEvery = RefineWeightsOptions().validation_every();

/// metrics.json's "asked": "auto" or the count.
nlohmann::json io_start_asked(const RunOptions& o) {
  return o.io_start() == kIoStartAuto ? nlohmann::json("auto") : nlohmann::json(o.io_start());
}

/// Whether RunOptions::io_start runs IO before DEN: a count always (check_io_start refused it where it does not
/// apply), auto where it applies (den from the k-means start, one process, a budget of at least
/// kIoStartAutoMinSeconds to size IO, and at least two validating images' worth of training images).
bool runs_io_start(const RunOptions& o, const PreparedObservations& train) {
  if (o.io_start() != kIoStartAuto) return o.io_start() > 0;
  return o.method() == "den" && o.init() == InitMethod::KMeans && !o.communicator().distributed() &&
         o.trainer().seconds() >= kIoStartAutoMinSeconds && train.m() >= 2 * kIoValidationEvery;
}

/// RunOptions::io_start: DEN's tables from IO's alternations (train/app/io_start.h), within half of what the
/// k-means start left of the budget; metrics.json "io_start" says what IO did.
void start_from_io(const RunOptions& o, const PreparedCapture& pc, const PreparedObservations& train,
                   const InitResult& init, Den& model, Fitted& f, PhaseClock& clock) {
  const double budget = o.trainer().seconds();
  const bool validated = o.io_start() == kIoStartAuto;
  const auto s = io_start(train, init, model->svbrdf(),
                          IoStartOptions(validated ? kIoStartAutoAlternations : o.io_start())
                              .seconds(budget > 0 ? std::max(1e-3, 0.5 * (budget - clock.total())) : 0.0)
                              .seed(o.trainer().seed())
                              .validation_every(validated ? kIoValidationEvery : 0));
  model->set_basis(s.B);
  f.run["io_start"] = s.report();
  f.run["io_start"]["asked"] = io_start_asked(o);
  f.run["io_start"]["validated"] = validated;
  clock.mark("io_start");
}

Fitted fit_den(const RunOptions& o, const PreparedCapture& pc, const fs::path& out) {
  const auto& split = pc.split;
  const auto& comm = o.communicator();
  const auto shard = training_shard(o, split);
  const auto& train = shard.data(split);
  Fitted f;
  PhaseClock clock(f.run["timings"]);
  auto model = make_model(o.n_c(), pc.capture, o.trainer().seed(), o.exact_shadowing(), o.dtype());
  auto init = initialise_basis(train, o.n_c(), pc.capture.f0,
                               InitOptions().method(o.init()).seed(o.trainer().seed()).parallel(shard.parallel));
  model->set_basis(init.B);
  // (A resumed run takes its tables from the checkpoint: IO would be time spent for nothing.)
  const fs::path checkpoint = out.empty() ? fs::path() : out / "checkpoint.pt";
  const bool resuming = o.resume() && !checkpoint.empty() && fs::exists(checkpoint);
  const bool io = runs_io_start(o, train);
  if (io && !resuming) start_from_io(o, pc, train, init, model, f, clock);
  if (io && resuming) f.run["io_start"] = {{"asked", io_start_asked(o)}, {"skipped", "resumed"}};
  const double eval_start = clock.total();
  f.run["psnr_init_db"] = psnr_from_mse(evaluate_mse(model, train, 4096, comm));
  // The ranks' budgets agree: each takes the slowest rank's start and pass.
  auto times = torch::tensor({clock.total(), clock.total() - eval_start}, torch::kFloat64);  // init, a full pass
  comm.max(times);
  const double init_s = times[0].item<double>(), pass_s = times[1].item<double>();
  clock.mark("init");
  f.run["pass_seconds"] = pass_s;
  auto trainer = o.trainer();
  // The budget covers the whole fit, as the baselines' do: training gets what the start leaves of it, less
  // three full passes: the trainer's closing evaluation (measured on pot1 at up to twice the pass above, its
  // memory no longer warm) and the final encoding (less than one).
  // The weights' refinement after training (train/refine_weights.h) took 6-8 full passes on pot1 and cat; it is
  // reserved 8 and runs only if the budget also leaves training a pass. It keeps the budget itself: its pass over
  // every point stops where the budget ends (refine_den_fit).
  const double refine_reserve = 8 * pass_s;
  const double left = trainer.seconds() - init_s - 3 * pass_s;
  const bool refine = o.refine_weights() && (trainer.seconds() <= 0 || left >= refine_reserve + pass_s);
  if (trainer.seconds() > 0) trainer.seconds(std::max(1e-3, left - (refine ? refine_reserve : 0.0)));
  trainer.parallel(shard.parallel);
  if (!out.empty()) {
    trainer.checkpoint(checkpoint.string()).resume(o.resume());
    auto fp = trainer.fingerprint();
    fp["init"] = o.init() == InitMethod::KMeans ? "kmeans" : "random";
    fp["test_stride"] = std::to_string(o.test_stride());
    fp["test_split"] = o.test_split();
    fp["excluded_images"] = excluded_images(o, pc).dump();
    fp["shadow_horizons"] = std::to_string(pc.shadow_horizons.points_changed());
    fp["drop_first"] = std::to_string(o.drop_first());
    // (absent without a counted IO start, auto included: older checkpoints resume, and a resumed run never
    // runs IO, its tables being the checkpoint's)
    if (o.io_start() > 0) fp["io_start"] = std::to_string(o.io_start());
    trainer.fingerprint(fp);
  }
  Progress progress(trainer.epochs(), o.progress() ? -1 : 0);
  auto r = fit(model, train, trainer, [&](const EpochLog& l) {
    if (comm.is_root()) progress.update(l);  // one log for the ranks of a data-parallel fit
  });
  progress.finish();
  clock.mark("train");
  f.run["epochs"] = r.epochs;
  f.run["train_seconds"] = r.seconds;
  f.run["stop_reason"] = r.stop_reason;
  f.run["resumed_from"] = r.resumed_from;
  f.run["light_holdout"] = o.trainer().light_holdout();
  f.run["world_size"] = comm.world_size();
  f.run["steps"] = r.steps;
  if (comm.distributed()) f.run["allreduce_seconds"] = r.allreduce_seconds;  // rank 0's
  if (!comm.is_root()) return f;  // rank 0 encodes every point, evaluates and writes
  f.fit = den_result(o.method(), model, split);
  clock.mark("encode");
  // The curve's clock is the fit's, from its start (the k-means start included), as the baselines' is.
  std::vector<TracePoint> trace;
  for (const auto& l : r.history) trace.push_back({init_s + l.seconds, l.loss});
  if (o.refine_weights() && !refine) f.run["refine_weights"] = {{"adopted", false}, {"why", "no time left for it"}};
  if (refine) {
    refine_den_fit(o, split, f, trace, clock);
    clock.mark("refine_weights");
  }
  f.fit->trace = std::move(trace);
  f.run["seconds"] = clock.total();
  return f;
}

Fitted fit_baseline(const RunOptions& o, const PreparedCapture& pc) {
  const auto& comm = o.communicator();
  TORCH_CHECK(!o.resume(), "den fit: --resume applies to den and rden; ", o.method(), " refits in one go");
  const auto shard = training_shard(o, pc.split, /*with_hash=*/false);
  auto bo = BaselineOptions()
                .n_c(o.n_c())
                .seed(o.trainer().seed())
                .seconds(o.trainer().seconds())
                .max_iterations(o.trainer().epochs())
                .f0(pc.capture.f0)
                .parallel(shard.parallel);
  Fitted f;
  PhaseClock clock(f.run["timings"]);
  const auto& train = shard.data(pc.split);
  std::unique_ptr<FittedSvbrdf> fit;
  if (o.method() == "io") fit = fit_io(train, bo);
  else if (o.method() == "dsc") fit = fit_dsc(train, bo);
  else fit = fit_acls(train, bo);
  clock.mark("train");
  const double seconds = clock.total();
  if (!fit->trace.empty()) f.run["psnr_init_db"] = psnr_from_mse(fit->trace.front().mse);
  f.run["epochs"] = fit->iterations;
  f.run["seconds"] = seconds;
  f.run["stop_reason"] = fit->stop_reason;
  f.run["resumed_from"] = 0;
  f.run["world_size"] = comm.world_size();
  if (comm.is_root()) f.fit = std::move(fit);  // every rank holds all points' weights; rank 0 reports
  return f;
}

/// What every report says about the capture and the model, beside the metrics.
void describe(nlohmann::json& j, const Capture& c, const CaptureSplit& s, const std::string& method, int64_t n_c) {
  j["data"] = c.name;
  j["source"] = c.source;
  j["method"] = method;
  j["n_c"] = n_c;
  j["n_points"] = c.obs.n_p();
  j["n_images"] = c.obs.m();
  j["n_test_images"] = static_cast<int64_t>(s.test.size());
  j["n_train_images"] = static_cast<int64_t>(s.train.size());
}

void write_outputs(const fs::path& out, const RunOptions& o, const PreparedCapture& pc, const FittedSvbrdf& fit,
                   const nlohmann::json& metrics) {
  auto model = model_json(o, pc, o.method(), o.n_c());
  // DEN's weights refined after training are not the encoder's: fit.pt holds them (train/refine_weights.h).
  const bool refined = is_den(o.method()) && metrics.contains("refine_weights") &&
                       metrics["refine_weights"].value("adopted", false);
  model["refined_weights"] = refined;
  write_text(out / "model.json", model.dump(1));
  if (!is_den(o.method()) || refined) write_state(out / "fit.pt", fit);
  write_basis(out, fit);
  write_images(out, fit, pc.capture, pc.split, o.all_images());
  write_trace(out / "trace.csv", fit);
  if (!pc.capture.report.is_null()) write_text(out / "capture.json", pc.capture.report.dump(1));
  if (pc.shadow_horizons.elevation.defined())
    write_shadow_horizons((out / "shadow_horizons.pt").string(), pc.shadow_horizons);
  write_text(out / "metrics.json", metrics.dump(1));
}

/// Find faulty images (train/app/faulty_images.h), say so on stderr, and leave them out unless kept.
void screen_images(PreparedCapture& pc) {
  const auto& o = pc.options;
  const auto options = FaultyImageOptions().seed(o.trainer().seed());
  const auto faulty = find_faulty_images(pc.capture, pc.split, options);
  pc.report["faulty_images"] = faulty_images_json(faulty, pc.capture, pc.split, options, o.keep_faulty_images());
  if (faulty.images.empty()) return;
  std::cerr << "den: " << faulty.images.size() << " of " << pc.capture.obs.m() << " images of "
            << pc.capture.source << " are faulty (robust z of their median misfit above " << options.threshold()
            << "):";
  for (int64_t j : faulty.images) std::cerr << " " << pc.capture.image_names.at(j) << " (z " << faulty.z[j] << ")";
  std::cerr << (o.keep_faulty_images() ? "; kept (--keep-faulty-images)\n"
                                       : "; left out of training and scoring (--keep-faulty-images keeps them)\n");
  if (!o.keep_faulty_images()) pc.split = exclude_images(pc.split, faulty.images, pc.capture.source);
}

/// Horizon maps where the height field misses shadows (train/app/shadow_refine.h): adopted, they set the
/// capture's V and the split is prepared again with it.
void refine_capture_shadows(PreparedCapture& pc) {
  const auto& o = pc.options;
  auto r = refine_shadows(pc.capture, pc.split, ShadowRefineOptions().seed(o.trainer().seed()));
  pc.report["shadow_horizons"] = r.report();
  if (!r.adopted) return;
  pc.capture.obs.V = r.V.to(pc.capture.obs.V.scalar_type());
  pc.shadow_horizons = std::move(r.horizons);
  pc.split = split_capture(pc.capture, o.test_stride(), o.test_split(),
                           excluded_images(o, pc).get<std::vector<int64_t>>());
}

/// With auto_terms: the terms chosen for the capture (train/app/term_select.h), into pc.capture and pc.options.
void choose_terms(PreparedCapture& pc) {
  auto choice = select_terms(pc.capture, pc.options);
  pc.report["terms"] = choice.report;
  pc.capture = std::move(choice.capture);
  pc.options = choice.options;
}

/// How OpenMP's threads wait in this process, as libgomp read it at load (the den command sets
/// GOMP_SPINCOUNT=1000 unless the user chose: examples/launcher/den_launcher.cpp).
std::string openmp_wait() {
  const char* p = std::getenv("OMP_WAIT_POLICY");
  if (p && *p) return std::string("OMP_WAIT_POLICY=") + p;
  const char* c = std::getenv("GOMP_SPINCOUNT");
  if (c && *c) return std::string("GOMP_SPINCOUNT=") + c;
  return "libgomp default";
}

RunOptions resolved(const RunOptions& options, const Capture& capture) {
  auto o = options;
  TORCH_CHECK(std::find(fit_methods().begin(), fit_methods().end(), o.method()) != fit_methods().end(),
              "den fit: unknown method '", o.method(), "'; expected den, rden, io, dsc or acls");
  if (o.method() == "rden") o.init(InitMethod::Random);
  if (o.method() == "den" && o.init() == InitMethod::Random) o.method("rden");
  // ACLS: Alldrin et al.'s 3 bases (DiLiGenT's own ACLS fits); the others: the capture's known count, else 9.
  const int64_t known = capture.z_true.defined()            ? capture.z_true.size(1)
                        : capture.material_weights.defined() ? capture.material_weights.size(1)
                                                             : 0;
  if (o.n_c() <= 0) o.n_c(o.method() == "acls" ? 3 : known > 0 ? known : 9);
  return o;
}
}  // namespace

const std::vector<std::string>& fit_methods() {
  static const std::vector<std::string> m{"den", "rden", "io", "dsc", "acls"};
  return m;
}

PreparedCapture load_prepared_capture(const RunOptions& o) {
  nlohmann::json timings;
  PhaseClock clock(timings);
  auto capture = load_capture(o.data(), CaptureOptions()
                                            .drop_first(o.drop_first())
                                            .brdf(o.brdf())
                                            .seed(o.trainer().seed())
                                            .texture_size(o.texture_size())
                                            .visibility(o.visibility()));
  clock.mark("load");
  auto pc = prepare_capture(std::move(capture), o);
  pc.report["timings"].update(timings);
  return pc;
}

namespace {
/// A capture must hold something to fit: some valid observation, and some valid observation with light on it.
/// Otherwise den fit refuses, saying how many observations were masked and why, instead of "fitting" nothing
/// (an RMSE of 0 over no values, outputs of an untrained model).
void check_observable(const Capture& c) {
  const auto& o = c.obs;
  const int64_t total = o.M.numel(), valid = o.M.sum().item<int64_t>();
  if (valid == 0) {
    std::ostringstream why;
    why << c.source << ": no valid observation: all " << total << " (" << o.n_p() << " points x " << o.m()
        << " images) are masked";
    if (c.saturated.defined() && c.saturated.numel() == total) {
      const int64_t saturated = c.saturated.sum().item<int64_t>();
      if (saturated > 0) why << "; " << saturated << " of them saturated (a channel at or above the saturation level)";
    }
    const int64_t below = (o.P.select(2, 0) <= kMinDmCosine).sum().item<int64_t>();
    if (below > 0) why << "; " << below << " with the light at or below the horizon (i.n <= " << kMinDmCosine << ")";
    TORCH_CHECK(false, why.str());
  }
  auto lit = (o.L.expand_as(o.I) > 0).any(2) & o.M;
  if (o.V.defined()) lit &= o.V > 0;
  TORCH_CHECK(lit.any().item<bool>(), c.source, ": no valid observation is lit: the irradiance L",
              o.V.defined() ? " times the visibility V" : "", " is zero at all ", valid,
              " valid observations, so there is no reflectance to fit");
}
}  // namespace

PreparedCapture prepare_capture(Capture loaded, const RunOptions& o) {
  check_observable(loaded);
  PreparedCapture pc;
  PhaseClock clock(pc.report["timings"]);
  pc.capture = adjust_capture(std::move(loaded), o.dtype(), o.normal_noise_deg(), o.general_model(),
                              o.trainer().seed());
  pc.options = o;
  clock.mark("adjust");
  if (o.auto_terms()) {
    choose_terms(pc);
    clock.mark("terms");
  }
  pc.split = split_capture(pc.capture, o.test_stride(), o.test_split());
  clock.mark("split");
  screen_images(pc);
  clock.mark("faulty_images");
  if (o.shadow_horizons()) {
    refine_capture_shadows(pc);
    clock.mark("shadow_horizons");
  }
  return pc;
}

namespace {
/// The output folder claimed for this process (den/io/folder_lock.h); nothing to claim without one, nor on the
/// ranks but 0 of a data-parallel fit (they never write there).
FolderLock claim_output(const RunOptions& o) {
  return o.out().empty() || !o.communicator().is_root() ? FolderLock() : FolderLock::acquire(o.out(), "den fit");
}

/// RunOptions::io_start's conditions, before anything loads.
void check_io_start(const RunOptions& o) {
  TORCH_CHECK(o.io_start() >= 0 || o.io_start() == kIoStartAuto, "den fit: --io-start must be auto or >= 0 (IO's ",
              "alternations before DEN; 0: none), got ", o.io_start());
  if (o.io_start() <= 0) return;  // (none, or auto: it applies where it can)
  TORCH_CHECK(o.method() == "den" && o.init() == InitMethod::KMeans, "den fit: --io-start starts DEN from IO's ",
              "tables after a k-means start; it does not apply to --method ", o.method(),
              o.init() == InitMethod::Random ? " with --init random" : "");
  TORCH_CHECK(!o.communicator().distributed(), "den fit: --io-start runs in one process (not under torchrun)");
}
}  // namespace

nlohmann::json run_fit(const RunOptions& options) {
  TORCH_CHECK(std::find(fit_methods().begin(), fit_methods().end(), options.method()) != fit_methods().end(),
              "den fit: unknown method '", options.method(), "'; expected den, rden, io, dsc or acls");
  check_io_start(options);
  const auto lock = claim_output(options);  // before the capture loads: a second run refuses at once
  return run_fit(options, load_prepared_capture(options));
}

nlohmann::json run_fit(const RunOptions& options, const PreparedCapture& pc) {
  auto chosen = options;
  if (options.auto_terms())  // the terms select_terms chose for this capture
    chosen.n_c(options.n_c() > 0 ? options.n_c() : pc.options.n_c()).brdf(pc.capture.brdf).visibility(pc.options.visibility());
  const auto o = resolved(chosen, pc.capture);
  check_io_start(o);
  const fs::path out = o.out();
  const auto lock = claim_output(o);
  auto f = is_den(o.method()) ? fit_den(o, pc, out) : fit_baseline(o, pc);
  if (!f.fit) {  // a rank but 0 of a data-parallel fit: rank 0 reports
    f.run["rank"] = o.communicator().rank();
    return f.run;
  }
  auto timings = pc.report.value("timings", nlohmann::json::object());
  timings.update(f.run["timings"]);
  PhaseClock clock(timings);
  auto j = fit_metrics(*f.fit, pc.split, pc.capture);
  clock.mark("metrics");
  j.update(f.run);
  if (stop_requested()) j["stopped_by"] = stop_reason_name();  // a baseline ended early at the request
  describe(j, pc.capture, pc.split, o.method(), o.n_c());
  j["threads"] = at::get_num_threads();
  j["world_size"] = o.communicator().world_size();
  j["openmp_wait"] = openmp_wait();
  j["blas_core"] = blas_core();
  j["kernel_isa"] = kernel_isa_name(kernel_isa());
  j["seed"] = o.trainer().seed();
  j["dtype"] = dtype_name(o.dtype());
  j["n_s"] = pc.capture.brdf.n_s();
  j["shadowing"] = pc.capture.brdf.shadowing();
  j["fresnel"] = pc.capture.brdf.fresnel();
  j["exact_shadowing"] = o.exact_shadowing();
  j["normal_noise_deg"] = o.normal_noise_deg();
  j["visibility"] = o.visibility() && pc.capture.obs.V.defined();
  j["test_split"] = o.test_split();
  j.update(pc.report);
  j["timings"] = timings;
  if (!o.out().empty()) {
    try {
      write_outputs(out, o, pc, *f.fit, j);
    } catch (const c10::Error& e) {
      TORCH_CHECK(false, "den fit: writing the outputs to ", out.string(), " failed: ", e.what_without_backtrace(),
                  ". Every file there is whole: each is written to a temporary and renamed into place only when "
                  "complete, so those not yet replaced are the previous ones",
                  is_den(o.method()) ? ", and checkpoint.pt holds this fit (den fit --resume writes them again)" : "");
    }
    clock.mark("outputs");
    j["timings"] = timings;  // (metrics.json itself cannot hold the time it took to write)
  }
  j["trace"] = nlohmann::json::array();
  for (const auto& t : f.fit->trace) j["trace"].push_back({t.seconds, t.mse});
  return j;
}

namespace {
nlohmann::json read_model_json(const fs::path& dir) {
  std::ifstream f(dir / "model.json");
  TORCH_CHECK(f.good(), "den: ", (dir / "model.json").string(), " is missing: not a den fit output folder");
  nlohmann::json m;
  try {
    f >> m;
  } catch (const std::exception& e) {
    TORCH_CHECK(false, "den: ", (dir / "model.json").string(), " is not valid JSON: ", e.what());
  }
  return m;
}

std::unique_ptr<FittedSvbrdf> load_fit(const fs::path& dir, const nlohmann::json& m, const PreparedCapture& pc) {
  const std::string method = m.value("method", std::string("den"));
  if (is_den(method)) {
    const auto dtype = m.value("dtype", std::string("float32")) == "float64" ? torch::kFloat64 : torch::kFloat32;
    auto model = make_model(m.at("n_c"), pc.capture, 0, m.value("exact_shadowing", false), dtype);
    load_model_state((dir / "checkpoint.pt").string(), model);  // refusals name it; load_saved_model adds model.json
    if (!m.value("refined_weights", false)) return den_result(method, model, pc.split);
  }
  TORCH_CHECK(is_den(method) || method == "io" || method == "dsc" || method == "acls", "den: ",
              (dir / "model.json").string(), ": unknown method '", method, "'");
  auto state = read_state(dir / "fit.pt");
  std::unique_ptr<FittedSvbrdf> fit;
  try {
    if (method == "io" || is_den(method)) fit = load_tabulated_fit(method, state);  // DEN: refined weights
    else if (method == "dsc") fit = load_dsc(state);
    else fit = load_acls(state);
  } catch (const c10::Error& e) {
    TORCH_CHECK(false, "den: ", (dir / "fit.pt").string(), " does not hold the ", method, " fit ",
                (dir / "model.json").string(), " describes: ", e.what_without_backtrace());
  }
  TORCH_CHECK(fit->weights().size(0) == pc.capture.obs.n_p(), "den: ", pc.capture.source, " has ",
              pc.capture.obs.n_p(), " points; the fit in ", dir.string(), " has ", fit->weights().size(0));
  return fit;
}
}  // namespace

namespace {
/// The capture a saved model was fitted to, loaded and split as for the fit (`m`: its model.json).
/// `horizons(n_p)` gives the fit's shadow horizons when model.json says it has them (train/app/shadow_refine.h).
void load_model_capture(SavedModel& s, const std::string& data, const std::string& where,
                        const std::function<ShadowHorizons(int64_t)>& horizons) {
  const auto& m = s.model;
  try {
    const auto brdf = BrdfOptions().n_s(m.at("n_s")).n_t(m.at("n_t")).shadowing(m.at("shadowing")).fresnel(m.at("fresnel"));
    s.data = data.empty() ? m.at("data").get<std::string>() : data;
    const auto dtype = m.value("dtype", std::string("float32")) == "float64" ? torch::kFloat64 : torch::kFloat32;
    auto& pc = s.capture;
    pc.capture = adjust_capture(
        load_capture(s.data, CaptureOptions()
                                 .drop_first(m.at("drop_first"))
                                 .brdf(brdf)
                                 .seed(m.at("seed"))
                                 .texture_size(m.value("texture_size", CaptureOptions().texture_size()))
                                 .visibility(m.value("visibility", true))),
        dtype, m.value("normal_noise_deg", 0.0), m.value("general_model", false), m.at("seed"));
    TORCH_CHECK(pc.capture.obs.channels() == m.at("channels").get<int64_t>(), "den: ", s.data, " has ",
                pc.capture.obs.channels(), " channels; the model was fitted to ", m.at("channels").get<int64_t>());
    if (m.value("shadow_horizons", false)) {  // the fit's V: the height field's with its horizons
      const auto h = horizons(pc.capture.obs.n_p());
      TORCH_CHECK(pc.capture.obs.V.defined() && pc.capture.light_dirs.defined(), "den: ", where, " says the fit has "
                  "shadow horizons, but ", s.data, " gives no height-field visibility to apply them to");
      pc.capture.obs.V = h.visibility(pc.capture.light_dirs, pc.capture.obs.V);
      pc.shadow_horizons = h;
    }
    // Fits from before the rotated split (2026-12-16) held out every stride-th image.
    pc.split = split_capture(pc.capture, m.at("test_stride"), m.value("test_split", std::string("stride")),
                             m.value("excluded_images", std::vector<int64_t>{}));
  } catch (const nlohmann::json::exception& e) {
    TORCH_CHECK(false, "den: ", where, ": a field is missing or of the wrong type: ", e.what());
  } catch (const c10::Error& e) {  // a value of model.json the capture refuses: name model.json too
    TORCH_CHECK(false, "den: ", where, ": the capture it describes cannot be loaded as it says: ",
                e.what_without_backtrace());
  }
}

/// A den export (train/app/export.h): the fit's state and its model.json, from DEN_svbrdf.
SavedModel load_exported_model(const std::string& path, const std::string& data) {
  auto asset = read_den_glb(path);
  const auto& d = asset.den;
  TORCH_CHECK(d.is_object() && d.value("format", std::string()) == "den-svbrdf" && d.value("version", 0) == 1 &&
                  d.contains("model") && d.contains("data"),
              "den: ", path, ": DEN_svbrdf.data is not a den export (expected format \"den-svbrdf\", version 1, ",
              "with model and data)");
  SavedModel s;
  s.dir = path;
  s.model = d.at("model");
  load_model_capture(s, data.empty() ? d.at("data").get<std::string>() : data, path + ": DEN_svbrdf.data.model",
                     [&](int64_t n_p) {
                       const auto& e = asset.den_tensors["shadow_horizons"];
                       const auto& set = asset.den_tensors["shadow_horizons_set"];
                       TORCH_CHECK(e.defined() && set.defined(), "den: ", path, ": DEN_svbrdf says the fit has "
                                   "shadow horizons but holds no 'shadow_horizons' and 'shadow_horizons_set'");
                       return checked_horizons(ShadowHorizons{e.to(torch::kFloat64), set}, n_p,
                                               path + ": DEN_svbrdf");
                     });
  std::map<std::string, torch::Tensor> state;
  for (const auto& [key, t] : asset.den_tensors)
    if (key.rfind("state.", 0) == 0) state[key.substr(6)] = t;
  s.fit = load_tabulated_fit(s.model.value("method", std::string("den")), state);
  const auto& points = asset.den_tensors["points"];
  const auto& c = s.capture.capture;
  TORCH_CHECK(points.defined() && c.pixel_index.defined() && points.numel() == c.pixel_index.numel() &&
                  torch::equal(points, c.pixel_index.to(torch::kInt64)),
              "den: ", path, ": the export's points (", points.defined() ? points.numel() : 0, ") are not the points of ",
              s.data, " (", c.obs.n_p(), "): the capture changed since the export");
  return s;
}
}  // namespace

SavedModel load_saved_model(const std::string& model_dir, const std::string& data) {
  if (lower_extension(model_dir) == "glb") return load_exported_model(model_dir, data);
  const fs::path dir = model_dir;
  TORCH_CHECK(fs::is_directory(dir), "den: model folder ", dir.string(), " does not exist (expected a den fit --out ",
              "folder or a den export .glb)");
  SavedModel s;
  s.dir = model_dir;
  s.model = read_model_json(dir);
  load_model_capture(s, data, (dir / "model.json").string(), [&](int64_t n_p) {
    return read_shadow_horizons((dir / "shadow_horizons.pt").string(), n_p);
  });
  try {
    s.fit = load_fit(dir, s.model, s.capture);
  } catch (const nlohmann::json::exception& e) {
    TORCH_CHECK(false, "den: ", (dir / "model.json").string(), ": a field is missing or of the wrong type: ", e.what());
  } catch (const c10::Error& e) {  // a value of model.json the model refuses (n_c 0, ...): name model.json
    const std::string what = e.what_without_backtrace();
    if (what.find((dir / "model.json").string()) != std::string::npos) throw;
    TORCH_CHECK(false, "den: ", (dir / "model.json").string(), ": the fit it describes cannot be loaded: ", what);
  }
  return s;
}

nlohmann::json run_eval(const std::string& model_dir, const std::string& data) {
  auto s = load_saved_model(model_dir, data);
  auto j = fit_metrics(*s.fit, s.capture.split, s.capture.capture);
  describe(j, s.capture.capture, s.capture.split, s.model.value("method", std::string("den")), s.model.at("n_c"));
  return j;
}

}  // namespace den
