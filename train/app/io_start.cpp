#include <den/train/app/io_start.h>

#include <den/modules/loss.h>
#include <den/modules/reprojection_loss.h>
#include <den/train/baselines/io.h>
#include <den/train/validation_split.h>

#include <chrono>

namespace den {

BestScore::BestScore(int64_t patience) : patience_(patience) {
  TORCH_CHECK(patience >= 1, "io_start: patience must be >= 1, got ", patience);
}

bool BestScore::add(double score) {
  if (best_index_ < 0 || score < best_) {  // (a tie keeps the earlier tables: fewer steps, the same score)
    best_ = score, best_index_ = count_, since_best_ = 0;
  } else {
    ++since_best_;
  }
  ++count_;
  return !patience_ran_out();
}

nlohmann::json IoStart::report() const {
  nlohmann::json j = {{"alternations", alternations}, {"stop_reason", stop_reason}, {"seconds", seconds},
                      {"adopted", adopted}, {"table_steps", table_steps}, {"psnr_before_db", psnr_from_mse(mse_start)},
                      {"psnr_after_db", psnr_from_mse(mse_end)}};
  if (!validation_mse.empty()) {
    nlohmann::json v = nlohmann::json::array();
    for (double e : validation_mse) v.push_back(psnr_from_mse(e));
    j["validation_images"] = validation_images;
    j["validation_psnr_db"] = v;  // per z step: the tables after 0, 1, 2, ... table steps
  }
  return j;
}

IoStart io_start(const PreparedObservations& train, const InitResult& init, const TabulatedSvbrdf& model,
                 const IoStartOptions& options) {
  TORCH_CHECK(options.alternations() >= 1, "io_start: alternations must be >= 1, got ", options.alternations());
  TORCH_CHECK(options.seconds() >= 0, "io_start: seconds must be >= 0, got ", options.seconds());
  TORCH_CHECK(options.validation_every() == 0 || options.validation_every() >= 2,
              "io_start: validation_every must be 0 (none) or >= 2, got ", options.validation_every());
  TORCH_CHECK(options.patience() >= 1, "io_start: patience must be >= 1, got ", options.patience());
  TORCH_CHECK(init.B.defined() && init.B.dim() == 3, "io_start: init.B must be the tables [n_s + 1, n_c, C]");
  TORCH_CHECK(init.labels.defined() && init.labels.numel() == train.n_p(), "io_start: init.labels must hold one ",
              "cluster per training point (", train.n_p(), "), got ", init.labels.defined() ? init.labels.numel() : 0);
  TORCH_CHECK(init.labels.numel() == 0 || init.labels.min().item<int64_t>() >= 0,
              "io_start: the start has no clusters (a random start, --init random); IO starts from k-means");
  const int64_t every = options.validation_every();
  TORCH_CHECK(every == 0 || train.m() >= 2 * every, "io_start: validating every ", every, "-th of ", train.m(),
              " training images leaves too few to fit (at least ", 2 * every, " images are needed)");
  const int64_t n_c = init.B.size(1);
  const double f0 = model.given_f0();
  const auto z0 = torch::one_hot(init.labels, n_c).to(torch::kFloat64);
  const auto t0 = std::chrono::steady_clock::now();
  IoStart out;
  PreparedObservations fit_on = train, validate;
  if (every > 0) {
    const auto split = validation_split(train.m(), every);
    fit_on = train.select_images(split.fit);
    validate = train.select_images(split.validate).to(torch::kFloat64);
    out.validation_images = static_cast<int64_t>(split.validate.size());
  }
  // Validated: score each z step's tables, keep the best, stop after `patience` steps without a better one.
  const double n_values = every > 0 ? std::max<double>(1.0, static_cast<double>(validate.n_values())) : 1.0;
  torch::Tensor best_B;
  BestScore score(options.patience());
  IoOptions io;
  if (every > 0)
    io.after_z_step([&](const torch::Tensor& B, const torch::Tensor& z) {
      const TabulatedSvbrdf tables(B, torch::full({n_c}, f0, torch::kFloat64), validate.terms.options,
                                   "io_start: B");
      const double mse = reprojection_squared_error(z, tables, validate).sse.item<double>() / n_values;
      out.validation_mse.push_back(mse);  // the index is the table steps behind B
      const auto scored = static_cast<int64_t>(out.validation_mse.size());
      const bool go_on = score.add(mse);
      if (score.best_index() + 1 == scored) best_B = B;
      return go_on && scored <= options.alternations();  // (the last tables scored: no table step after them)
    });
  // (Validated, one more z step than alternations: the last tables' score comes from the step after them.)
  const int64_t cap = options.alternations() + (every > 0 ? 1 : 0);
  const auto fit = fit_io_from(fit_on, init.B, z0,
                               BaselineOptions().n_c(n_c).seed(options.seed()).seconds(options.seconds())
                                   .max_iterations(cap).f0(f0),
                               io);
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  out.alternations = fit->iterations;
  out.stop_reason = score.patience_ran_out() ? "validation" : fit->stop_reason == "caller" ? "iterations" : fit->stop_reason;
  if (!fit->trace.empty()) out.mse_start = fit->trace.front().mse, out.mse_end = fit->trace.back().mse;
  if (every == 0) {
    out.B = fit->state().at("B").to(init.B.scalar_type());
    out.table_steps = out.alternations;
    return out;
  }
  out.adopted = score.best_index() > 0 &&
                score.best() < (1.0 - options.min_validation_gain()) * out.validation_mse.front();
  out.table_steps = out.adopted ? score.best_index() : 0;
  out.B = out.adopted ? best_B.to(init.B.scalar_type()) : init.B;
  return out;
}

}  // namespace den
