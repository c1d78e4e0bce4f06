// `den bench frontier`: the speed/accuracy trade of every method. den's default (den fit with no options but
// the budget, its epoch cap included) and each baseline (without a cap on its iterations: train/app/frontier.h)
// fit the same prepared capture once per budget, from 5 s up to --seconds; per budget and method the training
// RMSE, the held-out PSNR and the fit's own wall time (the k-means start included) go to frontier.csv,
// frontier.json and frontier.png (held-out PSNR against wall time, one curve per method). The wall time against
// the budget is also the check that every method keeps it.
#include "commands.h"

#include <den/train/app/outputs.h>
#include <den/io/plot.h>
#include <den/train/app/frontier.h>
#include <den/train/app/run.h>

#include <filesystem>
#include <fstream>
#include <iostream>

namespace den::cli {
namespace {
namespace fs = std::filesystem;

struct FrontierArgs {
  std::string data, out = "frontier";
  double seconds = 100;
  std::vector<std::string> methods{method_name(Method::Den), method_name(Method::Io), method_name(Method::Acls),
                                   method_name(Method::Dsc)};
  uint64_t seed = 0;
  int64_t den_epochs = 0;  // 0: den fit's cap
};

void run_frontier(const FrontierArgs& a, const GlobalOptions& global) {
  apply_threads(global);
  fs::create_directories(a.out);
  // One prepared capture for every fit: loading, shadows and the faulty-image screening are not any method's.
  const auto pc = load_prepared_capture(RunOptions().data(a.data).trainer(TrainerOptions().seed(a.seed)));
  const auto csv_path = (fs::path(a.out) / "frontier.csv").string();
  std::ofstream csv(csv_path);
  csv.precision(9);
  csv << "method,budget_s,seconds,rmse,psnr_db,psnr_test_db,iterations,stop_reason\n";
  nlohmann::json rows = nlohmann::json::array();
  for (const double budget : budgets_up_to(a.seconds)) {
    for (const auto& method : a.methods) {
      std::cerr << "frontier: " << method << " for " << budget << " s ...\n";
      // den's methods at den fit's defaults, the baselines uncapped (train/app/frontier.h).
      auto j = run_fit(
          frontier_run_options(FrontierFit(method, budget).data(a.data).seed(a.seed).den_epochs(a.den_epochs)), pc);
      const double over = j.at("seconds").get<double>() / budget - 1.0;
      nlohmann::json row = {{"method", method},          {"budget_s", budget},
                            {"seconds", j.at("seconds")}, {"over_budget", over},
                            {"rmse", j.at("rmse")},       {"psnr_db", j.at("psnr_db")},
                            {"psnr_test_db", j.at("psnr_test_db")},
                            {"iterations", j.at("epochs")}, {"stop_reason", j.at("stop_reason")},
                            {"timings", j.at("timings")}};
      if (j.contains("refine_weights")) row["refine_weights"] = j["refine_weights"];
      if (j.contains("io_start")) row["io_start"] = j["io_start"];
      std::cerr << "  " << method << ": " << j.at("psnr_db").get<double>() << " / "
                << j.value("psnr_test_db", nlohmann::json()).dump() << " dB in " << j.at("seconds").get<double>()
                << " s (" << 100 * over << " % over the budget; " << j.at("stop_reason").get<std::string>() << ")\n";
      csv << method << "," << budget << "," << j.at("seconds").get<double>() << "," << j.at("rmse").get<double>()
          << "," << j.at("psnr_db").get<double>() << "," << j.value("psnr_test_db", 0.0) << "," << j.at("epochs")
          << "," << j.at("stop_reason").get<std::string>() << "\n";
      csv.flush();
      rows.push_back(row);
    }
  }
  TORCH_CHECK(csv.good(), "cannot write ", csv_path);
  std::vector<PlotSeries> series;
  for (const auto& method : a.methods) series.push_back({method, csv_path, 3, 6, 1, method});
  const auto why = plot_png((fs::path(a.out) / "frontier.png").string(), series,
                            {"Held-out PSNR against wall time: " + pc.capture.name, "fit wall time (s)",
                             "held-out PSNR (dB)", true, false});
  if (!why.empty()) std::cerr << "frontier: no PNG: " << why << "\n";
  // Per budget: the best held-out PSNR, and how far den's default is below it.
  nlohmann::json summary = nlohmann::json::array();
  for (const double budget : budgets_up_to(a.seconds)) {
    double best = -1e300, den_test = -1e300, best_train = -1e300, den_train = -1e300;
    std::string best_method;
    for (const auto& r : rows) {
      if (r["budget_s"].get<double>() != budget || r["psnr_test_db"].is_null()) continue;
      const double t = r["psnr_test_db"], p = r["psnr_db"];
      if (t > best) best = t, best_method = r["method"];
      best_train = std::max(best_train, p);
      if (r["method"] == method_name(Method::Den)) den_test = t, den_train = p;
    }
    summary.push_back({{"budget_s", budget}, {"best_test_method", best_method}, {"best_psnr_test_db", best},
                       {"den_below_best_test_db", best - den_test}, {"den_below_best_train_db", best_train - den_train}});
  }
  nlohmann::json out = {{"data", pc.capture.name}, {"threads", at::get_num_threads()}, {"runs", rows},
                        {"summary", summary}, {"csv", csv_path}};
  write_text(fs::path(a.out) / "frontier.json", out.dump(1));
  std::cout << nlohmann::json({{"data", pc.capture.name}, {"summary", summary}}).dump() << std::endl;
}
}  // namespace

std::vector<double> budgets_up_to(double top) {
  std::vector<double> out;
  for (double decade = 1; decade * 5 < top * 1.0001; decade *= 10)
    for (double f : {5.0, 10.0, 20.0})
      if (decade * f < top * 0.999) out.push_back(decade * f);
  out.push_back(top);
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

void add_frontier_bench(CLI::App& bench, const GlobalOptions& global) {
  auto a = std::make_shared<FrontierArgs>();
  auto* cmd = bench.add_subcommand("frontier", "Held-out PSNR against wall time of den's default and every method");
  cmd->add_option("--data", a->data, "DiLiGenT folder or scene.json (default: the built-in synthetic capture)");
  cmd->add_option("--seconds", a->seconds, "largest budget; budgets run 5, 10, 20, 50, ... up to it")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--out", a->out, "folder for frontier.csv, frontier.json and frontier.png")->capture_default_str();
  cmd->add_option("--methods", a->methods, "methods to run (den fit's, den-unrefined: den without the "
                  "closing refinement of the weights, and den-kmeans: den without the IO start)")
      ->capture_default_str();
  cmd->add_option("--seed", a->seed, "seed");
  cmd->add_option("--den-epochs", a->den_epochs,
                  "cap on the epochs of den's methods (default 0: den fit's, " +
                      std::to_string(TrainerOptions().epochs()) + "; 1000000 lifts it)")
      ->check(CLI::NonNegativeNumber);
  cmd->callback([a, &global] {
    for (const auto& m : a->methods) frontier_run_options(FrontierFit(m, 1.0));  // refuse a bad name before any fit
    run_frontier(*a, global);
  });
}

}  // namespace den::cli
