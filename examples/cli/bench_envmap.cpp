// `den bench envmap`: how the environment-lighting estimator (den/render/environment_shading.h) converges with
// environment samples per pixel (spp). A grey Lambertian (albedo 0.8) at --points random normals, viewed along its
// normals, under the map; each estimate is held against the quadrature reference (environment_reference, exact for
// the piecewise-constant map up to the midpoint rule inside each pixel). Prints, per spp, the relative RMS error
// over the points and the seconds; writes envmap_convergence.csv and .png (log-log, with the 1 / sqrt(spp) line
// through the first point) to --out.
#include "commands.h"

#include <den/io/plot.h>
#include <den/render/environment_shading.h>

#include <ATen/CPUGeneratorImpl.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>

namespace den::cli {
namespace {

struct EnvmapArgs {
  std::string envmap, out = ".";
  int64_t points = 200;
  std::vector<int64_t> env_samples{4, 16, 64, 256, 1024, 4096};
};

void run_envmap_bench(const EnvmapArgs& a, const GlobalOptions& global) {
  apply_threads(global);
  const auto map = EnvironmentMap::read(a.envmap);
  auto gen = at::detail::createCPUGenerator(1);
  auto n = torch::randn({a.points, 3}, gen, torch::kFloat64);
  n = n / n.norm(2, 1, true);
  auto t0 = std::chrono::steady_clock::now();
  auto reference = environment_reference(map, lambertian_brdf({0.8, 0.8, 0.8}), n, n);
  const double reference_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::filesystem::create_directories(a.out);
  const std::string csv = (std::filesystem::path(a.out) / "envmap_convergence.csv").string();
  std::ofstream table(csv);
  table << "spp,rel_rms_error,sqrt_reference,seconds\n";
  nlohmann::json rows = nlohmann::json::array();
  double first = 0;
  for (int64_t spp : a.env_samples) {
    t0 = std::chrono::steady_clock::now();
    auto L = shade_environment(map, lambertian_brdf({0.8, 0.8, 0.8}), n, n, EnvironmentShadingOptions().spp(spp).seed(7));
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double err = ((L - reference) / reference.clamp_min(1e-12)).pow(2).mean().sqrt().item<double>();
    if (rows.empty()) first = err * std::sqrt(static_cast<double>(spp));
    table << spp << "," << err << "," << first / std::sqrt(static_cast<double>(spp)) << "," << s << "\n";
    rows.push_back({{"spp", spp}, {"rel_rms_error", err}, {"seconds", s},
                    {"samples_per_s", static_cast<double>(spp * a.points) / s}});
  }
  table.close();
  const std::string png = (std::filesystem::path(a.out) / "envmap_convergence.png").string();
  PlotOptions plot;
  plot.title = "environment lighting: relative RMS error against spp (log-log)";
  plot.x_label = "samples per pixel";
  plot.y_label = "relative RMS error";
  plot.log_x = true;
  plot.log_y = true;
  const std::string why = plot_png(png, {{"MIS estimate", csv, 1, 2}, {"1 / sqrt(spp)", csv, 1, 3}}, plot);
  nlohmann::json j = {{"envmap", a.envmap}, {"height", map.height()}, {"width", map.width()},
                      {"points", a.points}, {"reference_seconds", reference_s}, {"runs", rows},
                      {"csv", csv}, {"png", why.empty() ? nlohmann::json(png) : nlohmann::json(nullptr)}};
  if (!why.empty()) j["png_error"] = why;
  std::cout << j.dump() << "\n";
}

}  // namespace

void add_envmap_bench(CLI::App& bench, const GlobalOptions& global) {
  auto args = std::make_shared<EnvmapArgs>();
  auto* cmd = bench.add_subcommand(
      "envmap", "Convergence of environment lighting with its samples per pixel (error, seconds, plot)");
  cmd->add_option("--envmap", args->envmap, "lat-long map (.exr or .hdr)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--out", args->out, "folder for envmap_convergence.csv and .png");
  cmd->add_option("--points", args->points, "random normals estimated")->check(CLI::PositiveNumber);
  cmd->add_option("--env-samples", args->env_samples, "environment samples per pixel to run, each even");
  refuse_renamed(*cmd, "--spp", "--env-samples");
  add_json_flag(*cmd);
  cmd->callback([args, &global] { run_envmap_bench(*args, global); });
}

}  // namespace den::cli
