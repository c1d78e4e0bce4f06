#include <den/train/trainer.h>

#include <den/train/adam_step.h>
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
namespace {
std::string str(double v) {
  std::ostringstream os;
  os.precision(17);
  os << v;
  return os.str();
}

Fingerprint full_fingerprint(const Den& model, const ObservationSource& data, const TrainerOptions& o) {
  Fingerprint f = o.fingerprint();
  f["data"] = !o.parallel().data_hash.empty() ? o.parallel().data_hash : data.hash();
  const auto& m = model->options;
  f["n_c"] = std::to_string(model->n_c());
  f["channels"] = std::to_string(model->channels());
  const auto& b = model->svbrdf().options();
  f["n_s"] = std::to_string(b.n_s());
  f["n_t"] = std::to_string(b.n_t());
  f["shadowing"] = std::to_string(b.shadowing());
  f["fresnel"] = std::to_string(b.fresnel());
  f["colocated"] = std::to_string(b.colocated());
  f["f0"] = str(model->svbrdf().given_f0());
  f["trainable_dm"] = std::to_string(m.trainable_dm());
  f["exact_shadowing"] = std::to_string(m.reprojection().exact_shadowing());
  f["dtype"] = c10::toString(model->rp->B.scalar_type());
  f["batch_size"] = std::to_string(o.batch_size());
  f["lr"] = str(o.lr());
  f["lr_basis"] = str(o.lr_basis());
  f["seed"] = std::to_string(o.seed());
  f["smoothness"] = str(o.smoothness());
  if (o.light_holdout() > 0) f["light_holdout"] = str(o.light_holdout());  // absent: old checkpoints resume
  if (o.lr_decay() > 0) f["lr_decay"] = str(o.lr_decay());
  if (o.half_observations()) f["observations"] = "half";
  return f;
}
}  // namespace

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

/// Adam over the encoder (rate lr) and B* (rate `basis_lr`).
std::unique_ptr<torch::optim::Adam> make_optimiser(Den& model, const TrainerOptions& options, double basis_lr) {
  std::vector<torch::optim::OptimizerParamGroup> groups;
  groups.emplace_back(model->encoder->parameters(), std::make_unique<torch::optim::AdamOptions>(options.lr()));
  groups.emplace_back(std::vector<torch::Tensor>{model->rp->B}, std::make_unique<torch::optim::AdamOptions>(basis_lr));
  return std::make_unique<torch::optim::Adam>(groups, torch::optim::AdamOptions(options.lr()));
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

/// lambda * mean((second difference of D along u)^2) / mean(D^2) (TrainerOptions::smoothness).
torch::Tensor smoothness_prior(Den& model, double weight) {
  const int64_t n_s = model->svbrdf().n_s();
  auto D = model->rp->B.narrow(0, 0, n_s);
  auto d2 = D.narrow(0, 2, n_s - 2) - 2 * D.narrow(0, 1, n_s - 2) + D.narrow(0, 0, n_s - 2);
  return weight * d2.pow(2).mean() / D.detach().pow(2).mean().clamp_min(1e-12);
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

/// The smoothness prior's gradient added to the gradients in place (TrainerOptions::smoothness).
void add_prior(StepContext& c) {
  if (c.options.smoothness() > 0) smoothness_prior(c.model, c.options.smoothness()).backward();
}

}  // namespace

namespace {
/// The bits of `w` where `hide` is false, +0 where it is true: the select as an AND with an all-ones or all-zeros
/// mask, with no branch (a branch on the hold-out's random half mispredicts every other entry: the hold-out, its
/// pattern drawn and these weights, took 0.235 ms per [1024, 84] batch on pot1 with it, 0.079 ms without).
template <typename scalar_t>
inline scalar_t zero_if(scalar_t w, bool hide) {
  using bits_t = std::conditional_t<sizeof(scalar_t) == 4, uint32_t, uint64_t>;  // as wide as the value
  static_assert(sizeof(scalar_t) == sizeof(bits_t), "float or double");
  bits_t b;
  std::memcpy(&b, &w, sizeof b);
  b &= static_cast<bits_t>(hide) - bits_t(1);  // hide: 0; else all ones
  std::memcpy(&w, &b, sizeof b);
  return w;
}

/// weight where `hidden` is false, 0 where it is true: weight.masked_fill(hidden, 0) to the bit, in one parallel
/// loop (ATen's masked_fill took 0.155 ms per [1024, 84] batch on pot1, 0.009 s of an epoch's 0.23 s).
torch::Tensor zero_where_hidden(const torch::Tensor& weight, const torch::Tensor& hidden) {
  if (!weight.is_contiguous() || !hidden.is_contiguous() || hidden.scalar_type() != torch::kBool ||
      (weight.scalar_type() != torch::kFloat && weight.scalar_type() != torch::kDouble))
    return weight.masked_fill(hidden, 0.0);
  auto out = torch::empty_like(weight);
  AT_DISPATCH_FLOATING_TYPES(weight.scalar_type(), "zero_where_hidden", [&] {
    const scalar_t* w = weight.data_ptr<scalar_t>();
    const bool* h = hidden.data_ptr<bool>();
    scalar_t* o = out.data_ptr<scalar_t>();
    at::parallel_for(0, weight.numel(), 1 << 14, [&](int64_t begin, int64_t end) {
      for (int64_t i = begin; i < end; ++i) o[i] = zero_if(w[i], h[i]);
    });
  });
  return out;
}
}  // namespace

HeldOutLights hold_out_lights(const PreparedObservations& batch, const torch::Tensor& hidden) {
  check_shape(hidden, "hidden", {batch.n_p(), batch.m()}, "bool [n_p, m] like the batch");
  HeldOutLights h;
  h.hidden = hidden;
  h.seen = batch;
  h.seen.dm_weight = zero_where_hidden(batch.dm_weight, hidden);
  return h;
}

HeldOutLights hold_out_lights(const PreparedObservations& batch, double fraction, at::Generator& gen) {
  return hold_out_lights(batch, random_mask(batch.n_p(), batch.m(), fraction, gen));
}

namespace {
/// One optimiser step on `batch`; returns the batch's loss (Eq. 10, over the hidden observations with the
/// light hold-out) with the count of values it averages (0: nothing to fit, no step taken).
SquaredError train_batch(StepContext& c, const PreparedObservations& batch) {
  SquaredError error;
  if (batch.n_values() == 0) return error;  // nothing to fit in an all-masked batch
  const auto& options = c.options;
  if (options.light_holdout() > 0) {
    // z must predict the observations hidden from DM from the others.
    const auto h = hold_out_lights(batch, options.light_holdout(), c.gen);
    error = c.model->squared_error(h.seen, batch, h.hidden);
  } else {
    error = c.model->squared_error(batch, batch);
  }
  if (error.n_values == 0) return error;
  auto loss = error.mse();
  auto objective = options.smoothness() > 0 ? loss + smoothness_prior(c.model, options.smoothness()) : loss;
  c.optimiser.zero_grad();
  objective.backward();
  adam_step(c.optimiser);
  ++c.steps;
  c.model->project();  // D >= 0, k_d >= 0, and DM's copy of B* refreshed
  error.sse = loss.detach();  // from here on: the batch's MSE, as logged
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
      local = c.model->squared_error(h.seen, batch, h.hidden);
    } else {
      local = c.model->squared_error(batch, batch);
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
  add_prior(c);
  adam_step(c.optimiser);
  ++c.steps;
  c.model->project();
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
  const int64_t m_all = width.item<int64_t>();
  auto gen = at::detail::createCPUGenerator(options.seed());
  const double table_scale = std::max(1e-6, model->svbrdf().ndf().detach().mean().item<double>());
  CheckpointMeta meta;
  meta.basis_lr = options.lr_basis() * table_scale;
  auto optimiser = make_optimiser(model, options, meta.basis_lr);
  meta.fingerprint = full_fingerprint(model, data, options);
  if (comm.distributed() && par.data_hash.empty()) {
    // Without a hash of all the data, the shards' hashes in rank order (a resumed run then needs the same ranks).
    auto hashes = comm.all_gather_rows(torch::full({1}, hash_prefix(meta.fingerprint["data"]), torch::kInt64));
    meta.fingerprint["data"] = hash_tensors({hashes});
  }
  comm.check_same(hash_prefix(fingerprint_hash(meta.fingerprint)), "the fit's fingerprint (options and data)");
  check_ranks_agree(model, comm, "at the start");
  FitResult result;
  if (options.resume() && std::ifstream(options.checkpoint()).good())
    resume_run(options, model, *optimiser, gen, meta, result);

  RunClock clock(meta.seconds, comm.distributed());
  StepContext step{model, *optimiser, gen, options, clock, m_all};
  auto elapsed = [&] { return clock.elapsed(); };
  double last_checkpoint_time = elapsed();
  auto write_checkpoint = [&] {
    if (options.checkpoint().empty()) return;
    meta.seconds = elapsed();
    if (comm.is_root()) save_checkpoint(options.checkpoint(), model, *optimiser, gen, meta);
    last_checkpoint_time = meta.seconds;
  };

  auto out_of_time = [&] { return options.seconds() > 0 && elapsed() >= options.seconds(); };
  // The rates of the schedule (TrainerOptions::lr_decay): the run's progress in [0, 1] by epochs or by the
  // budget, whichever is further on; full rates before the last lr_decay of it, then a half cosine to 2 %.
  const double base_rates[2] = {options.lr(), meta.basis_lr};
  int64_t current_epoch = meta.epoch + 1;
  auto set_rates = [&](double within_epoch) {
    if (options.lr_decay() <= 0) return;
    double progress = (static_cast<double>(current_epoch - 1) + within_epoch) / static_cast<double>(std::max<int64_t>(1, options.epochs()));
    if (options.seconds() > 0) progress = std::max(progress, elapsed() / options.seconds());
    const double start = 1.0 - options.lr_decay(), x = std::clamp((progress - start) / options.lr_decay(), 0.0, 1.0);
    const double factor = progress <= start ? 1.0 : 0.02 + 0.98 * 0.5 * (1.0 + std::cos(M_PI * x));
    for (int g = 0; g < 2; ++g)
      static_cast<torch::optim::AdamOptions&>(optimiser->param_groups()[g].options()).lr(base_rates[g] * factor);
  };
  model->sync_dm();
  result.stop_reason = "epochs";
  // A stop request (den/util/interrupt.h): the run so far saved, then Interrupted says how to go on.
  auto stop = [&](int64_t epoch) {
    write_checkpoint();
    std::ostringstream m;
    m << "fit: stopped by " << stop_reason_name() << " in epoch " << epoch;
    if (meta.cursor.active()) m << " after " << meta.cursor.next << " of " << meta.cursor.order.numel() << " points";
    if (options.checkpoint().empty())
      m << "; no checkpoint was asked for, so the run cannot be resumed";
    else
      m << "; " << options.checkpoint() << " holds the run, and resuming it (den fit --resume) continues exactly";
    throw Interrupted(m.str(), stop_signal());
  };
  for (int64_t epoch = meta.epoch + 1; epoch <= options.epochs(); ++epoch) {
    if (clock.stop()) stop(epoch);
    if (out_of_time()) {
      result.stop_reason = "seconds";
      break;
    }
    EpochLog log;
    log.epoch = epoch;
    // The epoch's loss: the batches' losses as they were trained on (a full pass afterwards would cost another
    // forward over all points; the final metrics are evaluated separately).
    current_epoch = epoch;
    EpochEnd end = EpochEnd::Completed;
    log.loss = train_epoch(step, data, set_rates, meta.cursor, &end);
    if (end == EpochEnd::StopRequest) stop(epoch);
    const bool completed = end == EpochEnd::Completed;
    TORCH_CHECK(std::isfinite(log.loss), "fit: the training loss became ", log.loss, " at epoch ", epoch,
                "; the last checkpoint (if any) is left as it was");
    log.psnr_db = psnr_from_mse(log.loss);
    log.seconds = elapsed();
    check_ranks_agree(model, comm, "after epoch " + std::to_string(epoch));
    result.history.push_back(log);
    meta.epoch = epoch;
    meta.loss_history.push_back(log.loss);
    meta.seconds_history.push_back(log.seconds);
    if (on_epoch) on_epoch(log);
    const bool by_count = options.checkpoint_epochs() > 0 && epoch % options.checkpoint_epochs() == 0;
    const bool by_time = options.checkpoint_seconds() > 0 && log.seconds - last_checkpoint_time >= options.checkpoint_seconds();
    if (by_count || by_time) write_checkpoint();
    if (!completed) {  // the budget ended this epoch part-way: it counts, and the run stops here
      result.stop_reason = "seconds";
      break;
    }
    if (on_plateau(result, options)) {
      result.stop_reason = "plateau";
      break;
    }
  }
  write_checkpoint();
  result.epochs = meta.epoch;
  result.seconds = clock.local_elapsed();
  result.steps = step.steps;
  result.allreduce_seconds = step.allreduce_seconds;
  result.loss = evaluate_mse(model, data, 4096, comm);
  result.psnr_db = psnr_from_mse(result.loss);
  return result;
}

}  // namespace den
