#include <train/trainer.h>

#include <chrono>
#include <cmath>

namespace den {

double psnr_from_mse(double mse) { return mse > 0 ? -10.0 * std::log10(mse) : std::numeric_limits<double>::infinity(); }

double evaluate_mse(Den& model, const PreparedObservations& data, int64_t batch_size) {
  torch::NoGradGuard no_grad;
  double sse = 0;
  const int64_t n_p = data.n_p();
  for (int64_t start = 0; start < n_p; start += batch_size) {
    auto idx = torch::arange(start, std::min(n_p, start + batch_size), torch::kInt64);
    auto batch = data.select(idx);
    auto out = model->forward(batch);
    sse += (out.rendered - batch.target).pow(2).sum().item<double>();
  }
  return sse / static_cast<double>(std::max<int64_t>(1, data.n_values()));
}

FitResult fit(Den& model, const PreparedObservations& data, const TrainerOptions& options,
              const std::function<void(const EpochLog&)>& on_epoch) {
  TORCH_CHECK(options.batch_size() >= 1, "fit: batch_size must be >= 1, got ", options.batch_size());
  TORCH_CHECK(options.epochs() >= 0, "fit: epochs must be >= 0, got ", options.epochs());
  auto gen = at::detail::createCPUGenerator(options.seed());
  torch::optim::Adam optimiser(model->parameters(), torch::optim::AdamOptions(options.lr()));
  const auto start = std::chrono::steady_clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(); };
  FitResult result;
  const int64_t n_p = data.n_p();
  model->sync_dm();
  for (int64_t epoch = 1; epoch <= options.epochs(); ++epoch) {
    auto order = torch::randperm(n_p, gen, torch::kInt64);
    for (int64_t s = 0; s < n_p; s += options.batch_size()) {
      auto batch = data.select(order.narrow(0, s, std::min(options.batch_size(), n_p - s)));
      if (batch.n_values() == 0) continue;  // nothing to fit in an all-masked batch
      auto out = model->forward(batch);
      auto loss = reconstruction_loss(out.rendered, batch);
      optimiser.zero_grad();
      loss.backward();
      optimiser.step();
      model->project();  // D >= 0, k_d >= 0, and DM's copy of B* refreshed
    }
    EpochLog log;
    log.epoch = epoch;
    log.loss = evaluate_mse(model, data, std::max<int64_t>(options.batch_size(), 4096));
    log.psnr_db = psnr_from_mse(log.loss);
    log.seconds = elapsed();
    result.history.push_back(log);
    if (on_epoch) on_epoch(log);
    if (options.seconds() > 0 && log.seconds >= options.seconds()) break;
  }
  result.epochs = static_cast<int64_t>(result.history.size());
  result.seconds = elapsed();
  result.loss = result.history.empty() ? evaluate_mse(model, data, 4096) : result.history.back().loss;
  result.psnr_db = psnr_from_mse(result.loss);
  return result;
}

}  // namespace den
