#include <den/train/trainer.h>

#include <den/train/adam_step.h>
#include <den/train/fingerprint.h>
#include <den/train/train_step.h>
#include <den/util/random_mask.h>

#include <ATen/Parallel.h>

#include <den/util/checks.h>
#include <den/util/interrupt.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <type_traits>

namespace den {
std::string hash_observations(const PreparedObservations& data) { return InMemoryObservations(data).hash(); }

double evaluate_mse(Den& model, const PreparedObservations& data, int64_t batch_size,
                    const Communicator& communicator) {
  return evaluate_mse(model, InMemoryObservations(data), batch_size, communicator);
}

double evaluate_mse(Den& model, const ObservationSource& data, int64_t batch_size,
                    const Communicator& communicator) {
  torch::NoGradGuard no_grad;
  double sse = 0;
  const int64_t n_p = data.n_p();
  for (int64_t start = 0; start < n_p; start += batch_size) {
    auto batch = data.range(start, std::min(n_p, start + batch_size));
    sse += model->squared_error(batch, batch).sse.item<double>();
  }
  double n_values = static_cast<double>(data.n_values());
  if (communicator.distributed()) {
    auto sums = torch::tensor({sse, n_values}, torch::kFloat64);
    communicator.sum(sums);
    sse = sums[0].item<double>();
    n_values = sums[1].item<double>();
  }
  return sse / std::max(1.0, n_values);
}

namespace {
void check_options(const TrainerOptions& options) {
  TORCH_CHECK(options.batch_size() >= 1, "fit: batch_size must be >= 1, got ", options.batch_size());
  TORCH_CHECK(options.epochs() >= 0, "fit: epochs must be >= 0, got ", options.epochs());
  TORCH_CHECK(options.light_holdout() >= 0.0 && options.light_holdout() < 1.0,
              "fit: light_holdout must be in [0, 1), got ", options.light_holdout());
  TORCH_CHECK(options.lr_decay() >= 0.0 && options.lr_decay() <= 1.0, "fit: lr_decay must be in [0, 1], got ",
              options.lr_decay());
  TORCH_CHECK(!options.resume() || !options.checkpoint().empty(), "fit: resume needs a checkpoint path");
}

/// The run so far, from a checkpoint: model, optimiser, generator, history.
void resume_run(const TrainerOptions& options, Den& model, torch::optim::Adam& optimiser, at::Generator& gen,
                CheckpointMeta& meta, FitResult& result) {
  meta = load_checkpoint(options.checkpoint(), model, optimiser, gen, meta.fingerprint);
  // The rate of B* was fixed by the table at the start of the run, not by the table now.
  static_cast<torch::optim::AdamOptions&>(optimiser.param_groups()[1].options()).lr(meta.basis_lr);
  result.resumed_from = meta.epoch;
  for (size_t k = 0; k < meta.loss_history.size(); ++k) {
    EpochLog l;
    l.epoch = static_cast<int64_t>(k) + 1;
    l.loss = meta.loss_history[k];
    l.psnr_db = psnr_from_mse(l.loss);
    l.seconds = meta.seconds_history[k];
    result.history.push_back(l);
  }
}

/// The run's clock and stop request as the ranks see them. One process: its own clock and stop_requested().
/// A data-parallel fit: the values all ranks agreed on at the last batch (the mean of their clocks, any rank's
/// request), so that every rank decays its rates, stops and checkpoints at the same batch.
class RunClock {
 public:
  RunClock(double seconds_before, bool distributed)
      : before_(seconds_before), distributed_(distributed), agreed_elapsed_(seconds_before) {}
  double local_elapsed() const {
    return before_ + std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }
  double elapsed() const { return distributed_ ? agreed_elapsed_ : local_elapsed(); }
  bool stop() const { return distributed_ ? agreed_stop_ : stop_requested(); }
  void agree(double elapsed, bool stop) {
    agreed_elapsed_ = elapsed;
    agreed_stop_ = stop;
  }

 private:
  const std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  const double before_;
  const bool distributed_;
  double agreed_elapsed_;
  bool agreed_stop_ = false;
};

/// What one step works on: the model, its optimiser and generator, the options, the run's clock, and in a
/// data-parallel fit the width m of the whole capture's layout (the hold-out pattern is drawn over it).
struct StepContext {
  Den& model;
  torch::optim::Adam& optimiser;
  at::Generator& gen;
  const TrainerOptions& options;
  RunClock& clock;
  int64_t m_all = 0;
  int64_t steps = 0;              ///< optimiser steps taken
  double allreduce_seconds = 0;  ///< time in reduce_step
};

/// fit()'s step in one process (train_step), counted.
SquaredError train_batch(StepContext& c, const PreparedObservations& batch) {
  auto error = train_step(c.model, c.optimiser, batch, c.options, c.gen);
  if (error.n_values > 0) ++c.steps;
  return error;
}

/// The same step in a data-parallel fit, on the batch `rows` (global point indices) of which this rank holds
/// some or none. Each rank draws the hold-out pattern of the whole batch (the generators agree), renders its own
/// points, and back-propagates its sum of squared errors; one all-reduce then sums the gradients, the errors and
/// their counts, the ranks' stop requests and clocks, and every rank divides by the batch's count and takes the
/// same Adam step. The pattern is drawn for every batch, an all-masked one included (no rank can tell).
SquaredError train_batch_parallel(StepContext& c, const ObservationSource& data, const torch::Tensor& rows) {
  const auto& par = c.options.parallel();
  const auto& shard = par.shard;
  auto inside = ((rows >= shard.begin) & (rows < shard.end)).nonzero().squeeze(1);
  auto batch = data.rows(rows.index_select(0, inside) - shard.begin);
  torch::Tensor hidden;
  if (c.options.light_holdout() > 0)
    hidden = random_mask(rows.numel(), c.m_all, c.options.light_holdout(), c.gen)
                 .index_select(0, inside)
                 .narrow(1, 0, batch.m());
  c.optimiser.zero_grad();
  SquaredError local;
  if (batch.n_p() > 0 && batch.n_values() > 0) {
    if (hidden.defined()) {
      const auto h = hold_out_lights(batch, hidden);
      local = batch_error(c.model, h.seen, batch, h.hidden);
    } else {
      local = batch_error(c.model, batch, batch, torch::Tensor());
    }
    if (local.n_values > 0) local.sse.backward();
  }
  std::vector<torch::Tensor> params;
  for (auto& group : c.optimiser.param_groups())
    for (auto& p : group.params()) params.push_back(p);
  const double sse = local.n_values > 0 ? local.sse.item<double>() : 0.0;
  const auto t0 = std::chrono::steady_clock::now();
  auto sums = reduce_step(par.communicator, params,
                          {sse, static_cast<double>(local.n_values), stop_requested() ? 1.0 : 0.0, c.clock.local_elapsed()});
  c.allreduce_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const int64_t world = par.communicator.world_size();
  c.clock.agree(sums[3] / world, sums[2] > 0);
  SquaredError error;
  error.n_values = static_cast<int64_t>(std::llround(sums[1]));
  if (error.n_values == 0) return error;
  for (auto& p : params) p.mutable_grad().div_(sums[1]);  // d(sse / n) over all ranks' points
  // The smoothness prior's gradient added to the summed ones (TrainerOptions::smoothness).
  if (c.options.smoothness() > 0) smoothness_prior(c.model, c.options.smoothness()).backward();
  optimiser_update(c.model, c.optimiser);
  ++c.steps;
  error.sse = torch::tensor(sums[0] / sums[1], torch::kFloat64);
  return error;
}

/// How a pass over the points ended.
enum class EpochEnd { Completed, Budget, StopRequest };

/// One pass over the points in a random order (or the rest of the pass `cursor` holds, from a checkpoint): the
/// batches' MSE as each was trained on. After each batch but the last, a spent budget ends the pass (it counts:
/// EpochEnd::Budget) and a stop request suspends it (EpochEnd::StopRequest: `cursor` then holds what resumes
/// it exactly); otherwise the pass completes and `cursor` is cleared. In a data-parallel fit the order is of all
/// ranks' points (the same on every rank) and each rank trains on its part of each batch.
double train_epoch(StepContext& c, const ObservationSource& data, const std::function<void(double)>& set_rates,
                   EpochCursor& cursor, EpochEnd* end) {
  *end = EpochEnd::Completed;
  const auto& options = c.options;
  const bool parallel = options.parallel().distributed();
  const int64_t n_p = parallel ? options.parallel().shard.total : data.n_p();
  if (!cursor.active()) cursor = EpochCursor{torch::randperm(n_p, c.gen, torch::kInt64)};
  TORCH_CHECK(cursor.order.numel() == n_p, "fit: the checkpoint's part-way epoch orders ", cursor.order.numel(),
              " points, the data has ", n_p);
  auto out_of_time = [&] { return options.seconds() > 0 && c.clock.elapsed() >= options.seconds(); };
  for (int64_t s = cursor.next; s < n_p; s += options.batch_size()) {
    set_rates(static_cast<double>(s) / static_cast<double>(n_p));
    auto rows = cursor.order.narrow(0, s, std::min(options.batch_size(), n_p - s));
    auto e = parallel ? train_batch_parallel(c, data, rows) : train_batch(c, data.rows(rows));
    cursor.next = s + options.batch_size();
    if (e.n_values == 0 && !parallel) continue;
    if (e.n_values > 0) {
      cursor.sse += e.sse.item<double>() * static_cast<double>(e.n_values);
      cursor.values += e.n_values;
    }
    if (cursor.next < n_p && c.clock.stop()) {
      *end = EpochEnd::StopRequest;
      return 0;
    }
    if (cursor.next < n_p && out_of_time()) {
      *end = EpochEnd::Budget;
      break;
    }
  }
  const double loss = cursor.sse / static_cast<double>(std::max<int64_t>(1, cursor.values));
  cursor = EpochCursor();
  return loss;
}

bool on_plateau(const FitResult& result, const TrainerOptions& options) {
  const int64_t pe = options.plateau_epochs();
  if (pe <= 0 || static_cast<int64_t>(result.history.size()) <= pe) return false;
  const double before = result.history[result.history.size() - 1 - pe].psnr_db;
  return result.history.back().psnr_db - before < options.plateau_min_db();
}
}  // namespace

PreparedObservations training_layout(const PreparedObservations& data, const Communicator& comm) {
  // A multi-view capture sees each point in a fraction of the images: train on each point's valid observations
  // only when that drops at least a quarter of the columns (the sums, and so the fit, are the same; DiLiGenT's
  // directional rigs keep their layout). In a data-parallel fit the ranks decide together, on the largest count
  // of any rank's points.
  auto kept = torch::full({1}, data.n_p() > 0 ? data.mask.sum(1).max().item<int64_t>() : 0, torch::kInt64);
  comm.max(kept);
  const int64_t m_kept = kept.item<int64_t>();
  auto layout = data;
  // Never read by the steps, so not gathered with every batch: the cosines (the parametric baselines' input) and
  // h.n (its DM weight is dm_weight; h's NDF lookup is h.index and h.weight).
  layout.cosines = torch::Tensor();
  layout.terms.cos_h = torch::Tensor();
  return 4 * m_kept <= 3 * data.m() ? layout.compacted() : layout;
}

namespace {
/// A data-parallel fit: the ranks hold the same data hash and options, and they still hold the same model
/// (every step is the same on all of them; this checks it, at the cost of one small all-reduce).
void check_ranks_agree(Den& model, const Communicator& comm, const std::string& what) {
  if (!comm.distributed()) return;
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> parts{model->rp->B.to(torch::kFloat64).sum().view({1})};
  for (const auto& p : model->encoder->parameters()) parts.push_back(p.to(torch::kFloat64).sum().view({1}));
  auto sums = torch::cat(parts);
  auto both = torch::cat({sums, -sums});
  comm.max(both);  // max and -min of each sum over the ranks
  const int64_t n = sums.numel();
  const bool same = torch::equal(both.narrow(0, 0, n), -both.narrow(0, n, n));
  TORCH_CHECK(same, "fit: rank ", comm.rank(), " of ", comm.world_size(), ": the ranks' models differ ", what,
              " (B* and the encoder's parameters must be the same on every rank): a rank started from another ",
              "model or runs other code, options or thread counts");
}

/// The first 60 bits of a hex digest, as an integer the ranks can compare.
int64_t hash_prefix(const std::string& hex) { return static_cast<int64_t>(std::stoull(hex.substr(0, 15), nullptr, 16)); }

std::string fingerprint_hash(const Fingerprint& f) {
  std::string text;
  for (const auto& [key, value] : f) text += key + "=" + value + "\n";
  auto bytes = torch::from_blob(text.data(), {static_cast<int64_t>(text.size())}, torch::kUInt8).clone();
  return hash_tensors({bytes});
}
}  // namespace

FitResult fit(Den& model, const PreparedObservations& data_in, const TrainerOptions& options,
              const std::function<void(const EpochLog&)>& on_epoch) {
  const PreparedObservations data = training_layout(data_in, options.parallel().communicator);
  if (options.half_observations()) return fit(model, HalfObservations(data), options, on_epoch);
  return fit(model, InMemoryObservations(data), options, on_epoch);
}

namespace {
/// The start of a run: B*'s rate, the optimiser and the fingerprint (checked to agree over the ranks, as the
/// models are), then, when resuming, the run so far from the checkpoint.
CheckpointMeta start_run(Den& model, const ObservationSource& data, const TrainerOptions& options,
                         std::unique_ptr<torch::optim::Adam>& optimiser, at::Generator& gen, FitResult& result) {
  const auto& par = options.parallel();
  const auto& comm = par.communicator;
  CheckpointMeta meta;
  meta.basis_lr = basis_learning_rate(model, options);
  optimiser = make_optimiser(model, options, meta.basis_lr);
  meta.fingerprint = training_fingerprint(model, data, options);
  if (comm.distributed() && par.data_hash.empty()) {
    // Without a hash of all the data, the shards' hashes in rank order (a resumed run then needs the same ranks).
    auto hashes = comm.all_gather_rows(torch::full({1}, hash_prefix(meta.fingerprint["data"]), torch::kInt64));
    meta.fingerprint["data"] = hash_tensors({hashes});
  }
  comm.check_same(hash_prefix(fingerprint_hash(meta.fingerprint)), "the fit's fingerprint (options and data)");
  check_ranks_agree(model, comm, "at the start");
  if (options.resume() && std::ifstream(options.checkpoint()).good())
    resume_run(options, model, *optimiser, gen, meta, result);
  return meta;
}

/// The rates of the schedule (TrainerOptions::lr_decay) at `within_epoch` (in [0, 1]) of `epoch`: the run's
/// progress in [0, 1] by epochs or by the budget, whichever is further on; full rates before the last lr_decay
/// of it, then a half cosine to 2 %.
void set_rates(StepContext& c, double basis_lr, int64_t epoch, double within_epoch) {
  const auto& options = c.options;
  if (options.lr_decay() <= 0) return;
  const double base_rates[2] = {options.lr(), basis_lr};
  double progress = (static_cast<double>(epoch - 1) + within_epoch) / static_cast<double>(std::max<int64_t>(1, options.epochs()));
  if (options.seconds() > 0) progress = std::max(progress, c.clock.elapsed() / options.seconds());
  const double start = 1.0 - options.lr_decay(), x = std::clamp((progress - start) / options.lr_decay(), 0.0, 1.0);
  const double factor = progress <= start ? 1.0 : 0.02 + 0.98 * 0.5 * (1.0 + std::cos(M_PI * x));
  for (int g = 0; g < 2; ++g)
    static_cast<torch::optim::AdamOptions&>(c.optimiser.param_groups()[g].options()).lr(base_rates[g] * factor);
}

/// The run's checkpoints: written (by rank 0) when due and at the end, and on a stop request before
/// den::Interrupted says how to go on.
struct RunCheckpoints {
  StepContext& c;
  CheckpointMeta& meta;
  double last_time;

  void write() {
    const auto& options = c.options;
    if (options.checkpoint().empty()) return;
    meta.seconds = c.clock.elapsed();
    if (options.parallel().communicator.is_root()) save_checkpoint(options.checkpoint(), c.model, c.optimiser, c.gen, meta);
    last_time = meta.seconds;
  }
  /// After `log`'s epoch: every checkpoint_epochs epochs, or checkpoint_seconds after the last.
  void after_epoch(const EpochLog& log) {
    const auto& options = c.options;
    const bool by_count = options.checkpoint_epochs() > 0 && log.epoch % options.checkpoint_epochs() == 0;
    const bool by_time = options.checkpoint_seconds() > 0 && log.seconds - last_time >= options.checkpoint_seconds();
    if (by_count || by_time) write();
  }
  [[noreturn]] void stop(int64_t epoch) {
    write();
    std::ostringstream m;
    m << "fit: stopped by " << stop_reason_name() << " in epoch " << epoch;
    if (meta.cursor.active()) m << " after " << meta.cursor.next << " of " << meta.cursor.order.numel() << " points";
    if (c.options.checkpoint().empty())
      m << "; no checkpoint was asked for, so the run cannot be resumed";
    else
      m << "; " << c.options.checkpoint() << " holds the run, and resuming it (den fit --resume) continues exactly";
    throw Interrupted(m.str(), stop_signal());
  }
};

/// The epochs from the one after `meta`'s up to options.epochs(), into `result` and `meta`; returns the stop
/// reason ("epochs", "seconds" or "plateau").
std::string run_epochs(StepContext& c, const ObservationSource& data, CheckpointMeta& meta, RunCheckpoints& checkpoints,
                       FitResult& result, const std::function<void(const EpochLog&)>& on_epoch) {
  const auto& options = c.options;
  const auto& comm = options.parallel().communicator;
  auto out_of_time = [&] { return options.seconds() > 0 && c.clock.elapsed() >= options.seconds(); };
  for (int64_t epoch = meta.epoch + 1; epoch <= options.epochs(); ++epoch) {
    if (c.clock.stop()) checkpoints.stop(epoch);
    if (out_of_time()) return "seconds";
    EpochLog log;
    log.epoch = epoch;
    // The epoch's loss: the batches' losses as they were trained on (a full pass afterwards would cost another
    // forward over all points; the final metrics are evaluated separately).
    EpochEnd end = EpochEnd::Completed;
    const auto rates = [&](double within_epoch) { set_rates(c, meta.basis_lr, epoch, within_epoch); };
    log.loss = train_epoch(c, data, rates, meta.cursor, &end);
    if (end == EpochEnd::StopRequest) checkpoints.stop(epoch);
    TORCH_CHECK(std::isfinite(log.loss), "fit: the training loss became ", log.loss, " at epoch ", epoch,
                "; the last checkpoint (if any) is left as it was");
    log.psnr_db = psnr_from_mse(log.loss);
    log.seconds = c.clock.elapsed();
    check_ranks_agree(c.model, comm, "after epoch " + std::to_string(epoch));
    result.history.push_back(log);
    meta.epoch = epoch;
    meta.loss_history.push_back(log.loss);
    meta.seconds_history.push_back(log.seconds);
    if (on_epoch) on_epoch(log);
    checkpoints.after_epoch(log);
    if (end != EpochEnd::Completed) return "seconds";  // the budget ended this epoch part-way: it counts
    if (on_plateau(result, options)) return "plateau";
  }
  return "epochs";
}
}  // namespace

FitResult fit(Den& model, const ObservationSource& data, const TrainerOptions& options,
              const std::function<void(const EpochLog&)>& on_epoch) {
  check_options(options);
  const auto& par = options.parallel();
  const auto& comm = par.communicator;
  TORCH_CHECK(!par.distributed() || (par.shard.total > 0 && par.shard.size() == data.n_p()),
              "fit: rank ", comm.rank(), " holds ", data.n_p(), " points, its shard says ", par.shard.size(),
              " of ", par.shard.total);
  // The hold-out pattern's width: the widest rank's layout (each rank's columns are a prefix of it).
  auto width = torch::full({1}, data.m(), torch::kInt64);
  comm.max(width);
  auto gen = at::detail::createCPUGenerator(options.seed());
  std::unique_ptr<torch::optim::Adam> optimiser;
  FitResult result;
  auto meta = start_run(model, data, options, optimiser, gen, result);
  RunClock clock(meta.seconds, comm.distributed());
  StepContext step{model, *optimiser, gen, options, clock, width.item<int64_t>()};
  RunCheckpoints checkpoints{step, meta, clock.elapsed()};
  model->sync_dm();
  result.stop_reason = run_epochs(step, data, meta, checkpoints, result, on_epoch);
  checkpoints.write();
  result.epochs = meta.epoch;
  result.seconds = clock.local_elapsed();
  result.steps = step.steps;
  result.allreduce_seconds = step.allreduce_seconds;
  result.loss = evaluate_mse(model, data, 4096, comm);
  result.psnr_db = psnr_from_mse(result.loss);
  return result;
}

}  // namespace den
