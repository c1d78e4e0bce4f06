#include <den/train/app/fit_method.h>

#include <den/train/baselines/baseline.h>
#include <den/train/tabulated_fit.h>
#include <den/train/trainer.h>

#include <algorithm>

namespace den {

TrainingShard training_shard(const RunOptions& o, const CaptureSplit& split, bool with_hash) {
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

Den make_model(int64_t n_c, const Capture& c, uint64_t seed, bool exact_shadowing, torch::ScalarType dtype) {
  torch::manual_seed(seed);  // the encoder's Glorot initialisation
  Den model(TabulatedSvbrdf::neutral(n_c, c.obs.channels(), c.brdf, c.f0),
            DenOptions().reprojection(ReProjectionOptions().exact_shadowing(exact_shadowing)));
  model->to(dtype);
  return model;
}

namespace {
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
}  // namespace

std::unique_ptr<FittedSvbrdf> den_result(const std::string& method, Den& model, const CaptureSplit& s) {
  return make_tabulated_fit(method, encode_all(model, s.prep_train), model->svbrdf());
}

Fitted fit_baseline(const RunOptions& o, const PreparedCapture& pc) {
  const auto& comm = o.communicator();
  const auto& method = method_info(o.method());
  TORCH_CHECK(!o.resume(), "den fit: --resume applies to den and rden; ", method.name, " refits in one go");
  TORCH_CHECK(method.fit, "den fit: ", method.name, " is not a baseline");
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
  auto fit = method.fit(shard.data(pc.split), bo);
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

}  // namespace den
