// fit_den (train/app/fit_method.h): DEN's start (k-means, or IO's tables: train/app/io_start.h), its share of
// the fit's budget, the training with checkpoints whose fingerprint names the run's options, the encoding of
// every point, and the closing refinement of the weights (train/refine_weights.h).
#include <den/train/app/fit_method.h>

#include <den/train/app/io_start.h>
#include <den/train/app/progress.h>
#include <den/train/fingerprint.h>
#include <den/train/refine_weights.h>
#include <den/train/tabulated_fit.h>

#include <algorithm>

namespace den {
namespace fs = std::filesystem;
namespace {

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
  f.fit = make_tabulated_fit(method_name(o.method()), weights.z, bases);
  if (weights.train_mse >= 0) trace.push_back({clock.total(), weights.train_mse});  // (unmeasured when partial)
}

/// RunOptions::io_start auto's split: the weights' refinement's (every 4th training image validates).
const int64_t kIoValidationEvery = RefineWeightsOptions().validation_every();

/// Whether RunOptions::io_start runs IO before DEN: a count always (run_fit refused it where it does not
/// apply), auto where it applies (den from the k-means start, one process, a budget of at least
/// kIoStartAutoMinSeconds to size IO, and at least two validating images' worth of training images).
bool runs_io_start(const RunOptions& o, const PreparedObservations& train) {
  if (o.io_start() != kIoStartAuto) return o.io_start() > 0;
  return o.method() == Method::Den && o.init() == InitMethod::KMeans && !o.communicator().distributed() &&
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
  f.run["io_start"]["asked"] = nlohmann::json(o).at("io_start");
  f.run["io_start"]["validated"] = validated;
  clock.mark("io_start");
}

/// DEN's start: k-means (or random) tables, then IO's where RunOptions::io_start says so. A resumed run takes
/// its tables from the checkpoint, so IO would be time spent for nothing.
void start_den(const RunOptions& o, const PreparedCapture& pc, const TrainingShard& shard, bool resuming,
               Den& model, Fitted& f, PhaseClock& clock) {
  const auto& train = shard.data(pc.split);
  auto init = initialise_basis(train, o.n_c(), pc.capture.f0,
                               InitOptions().method(o.init()).seed(o.trainer().seed()).parallel(shard.parallel));
  model->set_basis(init.B);
  if (!runs_io_start(o, train)) return;
  if (resuming)
    f.run["io_start"] = {{"asked", nlohmann::json(o).at("io_start")}, {"skipped", "resumed"}};
  else
    start_from_io(o, pc, train, init, model, f, clock);
}

/// How DEN's share of the budget is spent: the start took init_s, a full pass over the points pass_s; the
/// trainer gets `train_seconds` (0: no budget), and the weights' refinement runs if `refine`.
struct DenBudget {
  double init_s = 0, pass_s = 0, train_seconds = 0;
  bool refine = false;
};

DenBudget den_budget(const RunOptions& o, Den& model, const PreparedObservations& train, Fitted& f,
                     PhaseClock& clock) {
  const auto& comm = o.communicator();
  const double eval_start = clock.total();
  f.run["psnr_init_db"] = psnr_from_mse(evaluate_mse(model, train, 4096, comm));
  // The ranks' budgets agree: each takes the slowest rank's start and pass.
  auto times = torch::tensor({clock.total(), clock.total() - eval_start}, torch::kFloat64);  // init, a full pass
  comm.max(times);
  DenBudget b;
  b.init_s = times[0].item<double>();
  b.pass_s = times[1].item<double>();
  clock.mark("init");
  f.run["pass_seconds"] = b.pass_s;
  // The budget covers the whole fit, as the baselines' do: training gets what the start leaves of it, less
  // three full passes: the trainer's closing evaluation (up to twice the pass above, its memory no longer warm)
  // and the final encoding (less than one). The weights' refinement after training (train/refine_weights.h) is
  // reserved 8 full passes (what it takes on DiLiGenT's objects) and runs only if the budget also leaves training
  // a pass. It keeps the budget itself: its pass over every point stops where the budget ends (refine_den_fit).
  const double seconds = o.trainer().seconds(), refine_reserve = 8 * b.pass_s;
  const double left = seconds - b.init_s - 3 * b.pass_s;
  b.refine = o.refine_weights() && (seconds <= 0 || left >= refine_reserve + b.pass_s);
  b.train_seconds = seconds > 0 ? std::max(1e-3, left - (b.refine ? refine_reserve : 0.0)) : 0.0;
  return b;
}

/// The checkpoint's fingerprint beyond the trainer's own (train/fingerprint.h): the run's options that shape the
/// training data or its start. io_start is absent without a counted IO start, auto included (checkpoints
/// written before it resume, and a resumed run never runs IO, its tables being the checkpoint's).
Fingerprint run_fingerprint(const RunOptions& o, const PreparedCapture& pc, Fingerprint fp) {
  const nlohmann::json run = o;
  add_to_fingerprint(fp, run, {"init", "test_stride", "test_split", "drop_first"});
  fp["excluded_images"] = fingerprint_text(excluded_images(o, pc));
  fp["shadow_horizons"] = fingerprint_text(pc.shadow_horizons.points_changed());
  if (o.io_start() > 0) add_to_fingerprint(fp, run, {"io_start"});
  return fp;
}

/// metrics.json's account of the training.
void report_training(const RunOptions& o, const FitResult& r, Fitted& f) {
  f.run["epochs"] = r.epochs;
  f.run["train_seconds"] = r.seconds;
  f.run["stop_reason"] = r.stop_reason;
  f.run["resumed_from"] = r.resumed_from;
  f.run["light_holdout"] = o.trainer().light_holdout();
  f.run["world_size"] = o.communicator().world_size();
  f.run["steps"] = r.steps;
  if (o.communicator().distributed()) f.run["allreduce_seconds"] = r.allreduce_seconds;  // rank 0's
}
}  // namespace

Fitted fit_den(const RunOptions& o, const PreparedCapture& pc, const fs::path& out) {
  const auto& split = pc.split;
  const auto& comm = o.communicator();
  const auto shard = training_shard(o, split);
  const auto& train = shard.data(split);
  Fitted f;
  PhaseClock clock(f.run["timings"]);
  auto model = make_model(o.n_c(), pc.capture, o.trainer().seed(), o.exact_shadowing(), o.dtype());
  const fs::path checkpoint = out.empty() ? fs::path() : out / "checkpoint.pt";
  start_den(o, pc, shard, o.resume() && !checkpoint.empty() && fs::exists(checkpoint), model, f, clock);
  const auto budget = den_budget(o, model, train, f, clock);
  auto trainer = o.trainer();
  if (trainer.seconds() > 0) trainer.seconds(budget.train_seconds);
  trainer.parallel(shard.parallel);
  if (!out.empty())
    trainer.checkpoint(checkpoint.string()).resume(o.resume()).fingerprint(run_fingerprint(o, pc, trainer.fingerprint()));
  Progress progress(trainer.epochs());
  const bool log = o.progress() && comm.is_root();  // one log for the ranks of a data-parallel fit
  auto r = fit(model, train, trainer, [&](const EpochLog& l) {
    if (log) progress.update(l);
  });
  if (log) progress.finish();
  clock.mark("train");
  report_training(o, r, f);
  if (!comm.is_root()) return f;  // rank 0 encodes every point, evaluates and writes
  f.fit = den_result(method_name(o.method()), model, split);
  clock.mark("encode");
  // The curve's clock is the fit's, from its start (the k-means start included), as the baselines' is.
  std::vector<TracePoint> trace;
  for (const auto& l : r.history) trace.push_back({budget.init_s + l.seconds, l.loss});
  if (o.refine_weights() && !budget.refine) f.run["refine_weights"] = {{"adopted", false}, {"why", "no time left for it"}};
  if (budget.refine) {
    refine_den_fit(o, split, f, trace, clock);
    clock.mark("refine_weights");
  }
  f.fit->trace = std::move(trace);
  f.run["seconds"] = clock.total();
  return f;
}

}  // namespace den
