#include <den/train/app/faulty_images.h>

#include <den/train/baselines/io.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iostream>

namespace den {
namespace {

// Half a percent of full scale: below it a pixel's log ratio is noise, not misfit.
constexpr double kFloor = 0.005;

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const size_t h = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + h, v.end());
  const double upper = v[h];
  if (v.size() % 2) return upper;
  return 0.5 * (upper + *std::max_element(v.begin(), v.begin() + h));
}

// s_j of each column of `obs` against the rendering `render` [n_p, m', C].
std::vector<double> misfit(const PreparedObservations& obs, const torch::Tensor& render) {
  std::vector<double> s;
  const auto r = render.to(torch::kFloat64);
  const auto t = obs.target.to(torch::kFloat64);
  for (int64_t j = 0; j < obs.m(); ++j) {
    const auto valid = obs.mask.select(1, j);
    const auto I = t.select(1, j).index({valid});
    const auto R = r.select(1, j).index({valid}).clamp_min(0.0);
    const auto log_ratio = ((I + kFloor) / (R + kFloor)).log().abs().flatten();
    s.push_back(log_ratio.numel() ? log_ratio.median().item<double>() : 0.0);
  }
  return s;
}

}  // namespace

FaultyImages find_faulty_images(const Capture& capture, const CaptureSplit& split,
                                const FaultyImageOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  FaultyImages f;
  const int64_t m = capture.obs.m();
  f.statistic.assign(m, 0.0);
  f.z.assign(m, 0.0);
  const int64_t n_p = split.prep_train.n_p();
  if (m < options.min_images() || split.train.size() < 2 || n_p < 2) return f;
  auto gen = at::detail::createCPUGenerator(options.seed());
  const auto points = torch::randperm(n_p, gen, torch::kInt64).slice(0, 0, std::min(options.points(), n_p));
  const auto train = split.prep_train.select(points);
  const auto fit = fit_io(train, BaselineOptions()
                                     .n_c(options.n_c())
                                     .max_iterations(options.iterations())
                                     .seed(options.seed())
                                     .f0(capture.f0));
  const auto s_train = misfit(train, fit->render(train));
  for (size_t k = 0; k < split.train.size(); ++k) f.statistic[split.train[k]] = s_train[k];
  if (!split.test.empty()) {
    const auto test = split.prep_test.select(points);
    const auto s_test = misfit(test, fit->render(test));
    for (size_t k = 0; k < split.test.size(); ++k) f.statistic[split.test[k]] = s_test[k];
  }
  std::vector<double> logs;
  std::vector<int64_t> scored;
  for (int64_t j = 0; j < m; ++j)
    if (f.statistic[j] > 0) {
      logs.push_back(std::log(f.statistic[j]));
      scored.push_back(j);
    }
  f.screened = logs.size() >= static_cast<size_t>(options.min_images());
  if (f.screened) {
    const double centre = median(logs);
    std::vector<double> deviation;
    for (double l : logs) deviation.push_back(std::abs(l - centre));
    // 1.4826 MAD estimates a Gaussian's sigma; the floor keeps identical images from dividing by zero.
    const double sigma = std::max(1.4826 * median(deviation), 1e-12);
    for (size_t k = 0; k < logs.size(); ++k) {
      f.z[scored[k]] = (logs[k] - centre) / sigma;
      if (f.z[scored[k]] > options.threshold()) f.images.push_back(scored[k]);
    }
  }
  f.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return f;
}

nlohmann::json faulty_images_json(const FaultyImages& f, const Capture& c, const CaptureSplit& split,
                                  const FaultyImageOptions& options, bool kept) {
  auto images = nlohmann::json::array();
  for (int64_t j : f.images)
    images.push_back({{"index", j},
                      {"name", j < static_cast<int64_t>(c.image_names.size()) ? c.image_names[j] : std::to_string(j)},
                      {"split", split.held_out(j) ? "test" : "train"},
                      {"statistic", f.statistic[j]},
                      {"z", f.z[j]}});
  return {{"screened", f.screened},
          {"threshold", options.threshold()},
          {"statistic", "median over valid observations of |log((I + 0.005) / (I^ + 0.005))|, I^ from IO (" +
                            std::to_string(options.n_c()) + " bases, " + std::to_string(options.iterations()) +
                            " alternation) on " + std::to_string(options.points()) + " points; robust z over images"},
          {"max_z", f.z.empty() ? 0.0 : *std::max_element(f.z.begin(), f.z.end())},
          {"images", images},
          {"kept", kept},
          {"seconds", f.seconds}};
}

}  // namespace den
