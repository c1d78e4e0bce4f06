#include <den/train/app/io_start.h>

#include <den/train/baselines/io.h>

#include <chrono>

namespace den {

IoStart io_start(const PreparedObservations& train, const InitResult& init, const IoStartOptions& options) {
  TORCH_CHECK(options.alternations() >= 1, "io_start: alternations must be >= 1, got ", options.alternations());
  TORCH_CHECK(options.seconds() >= 0, "io_start: seconds must be >= 0, got ", options.seconds());
  TORCH_CHECK(init.B.defined() && init.B.dim() == 3, "io_start: init.B must be the tables [n_s + 1, n_c, C]");
  TORCH_CHECK(init.labels.defined() && init.labels.numel() == train.n_p(), "io_start: init.labels must hold one ",
              "cluster per training point (", train.n_p(), "), got ", init.labels.defined() ? init.labels.numel() : 0);
  TORCH_CHECK(init.labels.numel() == 0 || init.labels.min().item<int64_t>() >= 0,
              "io_start: the start has no clusters (a random start, --init random); IO starts from k-means");
  const int64_t n_c = init.B.size(1);
  const auto z0 = torch::one_hot(init.labels, n_c).to(torch::kFloat64);
  const auto t0 = std::chrono::steady_clock::now();
  const auto fit = fit_io_from(train, init.B, z0,
                               BaselineOptions()
                                   .n_c(n_c)
                                   .seed(options.seed())
                                   .seconds(options.seconds())
                                   .max_iterations(options.alternations())
                                   .f0(options.f0()));
  IoStart out;
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  out.B = fit->state().at("B").to(init.B.scalar_type());
  out.alternations = fit->iterations;
  out.stop_reason = fit->stop_reason;
  if (!fit->trace.empty()) out.mse_start = fit->trace.front().mse, out.mse_end = fit->trace.back().mse;
  return out;
}

}  // namespace den
