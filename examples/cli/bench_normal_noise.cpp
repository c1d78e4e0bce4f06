// `den bench normal-noise`: the paper's Sec. 5.5. The normals' polar angles are perturbed by uniform noise of
// growing amplitude (seeded), DEN is fitted with the perturbed normals, and the reconstruction RMSE against the
// photographs is reported per level (CSV, PNG, JSON).
#include "commands.h"

#include <den/io/plot.h>
#include <den/train/app/run.h>

#include <filesystem>
#include <fstream>
#include <iostream>

namespace den::cli {
namespace {
namespace fs = std::filesystem;

struct NoiseArgs {
  std::string data, out = "normal_noise";
  double seconds = 30, max_deg = 10;
  int64_t levels = 11, n_c = 0;
  uint64_t seed = 0;
};

void run_normal_noise(const NoiseArgs& a, const GlobalOptions& global) {
  apply_threads(global);
  TORCH_CHECK(a.levels >= 2, "bench normal-noise: --levels must be >= 2");
  fs::create_directories(a.out);
  const auto csv_path = (fs::path(a.out) / "normal_noise.csv").string();
  std::ofstream csv(csv_path);
  csv.precision(9);
  csv << "amplitude_deg,rmse,rmse_test,psnr_db,psnr_test_db,seconds\n";
  nlohmann::json levels = nlohmann::json::array();
  std::string name;
  for (int64_t k = 0; k < a.levels; ++k) {
    const double amp = a.max_deg * static_cast<double>(k) / static_cast<double>(a.levels - 1);
    auto j = run_fit(RunOptions()
                         .data(a.data)
                         .n_c(a.n_c)
                         .normal_noise_deg(amp)
                         .trainer(TrainerOptions().epochs(1000000).seconds(a.seconds).seed(a.seed).light_holdout(0))  // the paper's loss
                         .progress(false));
    name = j.at("data");
    csv << amp << "," << j.at("rmse").get<double>() << "," << j.value("rmse_test", 0.0) << ","
        << j.at("psnr_db").get<double>() << "," << j.value("psnr_test_db", 0.0) << "," << j.at("seconds").get<double>() << "\n";
    levels.push_back({{"amplitude_deg", amp}, {"rmse", j.at("rmse")}, {"rmse_test", j.at("rmse_test")},
                      {"psnr_db", j.at("psnr_db")}, {"psnr_test_db", j.at("psnr_test_db")}});
    std::cerr << "normal noise " << amp << " deg: rmse " << j.at("rmse").get<double>() << " (held out "
              << j.at("rmse_test") << ")\n";
  }
  csv.close();
  TORCH_CHECK(csv.good(), "cannot write ", csv_path);
  const auto why = plot_png((fs::path(a.out) / "normal_noise.png").string(),
                            {{"training", csv_path, 1, 2}, {"held out", csv_path, 1, 3}},
                            {"RMSE against normal noise: " + name, "noise amplitude (degrees)", "RMSE"});
  if (!why.empty()) std::cerr << "normal-noise: no PNG: " << why << "\n";
  std::cout << nlohmann::json({{"data", name}, {"seed", a.seed}, {"budget_s", a.seconds}, {"levels", levels}}).dump()
            << std::endl;
}
}  // namespace

void add_normal_noise_bench(CLI::App& bench, const GlobalOptions& global) {
  auto a = std::make_shared<NoiseArgs>();
  auto* cmd = bench.add_subcommand("normal-noise", "RMSE of DEN fits with perturbed normals (paper Sec. 5.5)");
  cmd->add_option("--data", a->data, "DiLiGenT folder (default: the built-in synthetic capture)");
  cmd->add_option("--seconds", a->seconds, "time budget of each fit")->check(CLI::PositiveNumber);
  cmd->add_option("--levels", a->levels, "noise levels, evenly from 0 to --max-deg");
  cmd->add_option("--max-deg", a->max_deg, "largest noise amplitude (degrees)");
  cmd->add_option("--out", a->out, "folder for normal_noise.csv and normal_noise.png");
  cmd->add_option("--nc", a->n_c, "number of bases (default: as den fit)");
  cmd->add_option("--seed", a->seed, "seed of the noise and the fits");
  add_json_flag(*cmd);
  cmd->callback([a, &global] { run_normal_noise(*a, global); });
}

}  // namespace den::cli
