// `den bench convergence`: the paper's Fig. 4. DEN (k-means start), RDEN (random start) and IO fit the same
// object with the same threads and time budget; their training RMSE against wall time goes to a CSV and a PNG,
// and one JSON object says when each reached IO's final RMSE.
//
// "den_refined" is DEN with den fit's closing exact step (the weights refined under the learnt bases), run once
// per budget up to a third of --seconds: when its training RMSE first reaches IO's final, and that time over
// IO's (den_refined_time_ratio).
//
// Each clock starts with its fit, the k-means start included. DEN's curve is each epoch's running batch loss
// (the batches' losses as they were trained on), which lags the model's current loss: a conservative figure
// for DEN. IO's is its exact training loss after each half-step.
#include "commands.h"

#include <den/io/plot.h>
#include <den/train/app/run.h>

#include <cctype>
#include <filesystem>
#include <fstream>
#include <iostream>

namespace den::cli {
namespace {
namespace fs = std::filesystem;

struct ConvergenceArgs {
  std::string data, out = "convergence";
  double seconds = 60;
  int64_t n_c = 0;
  uint64_t seed = 0;
};

/// First time the curve is at or below `rmse` (null if never).
nlohmann::json time_to(const nlohmann::json& trace, double rmse) {
  for (const auto& p : trace)
    if (std::sqrt(p[1].get<double>()) <= rmse) return p[0].get<double>();
  return nullptr;
}

/// DEN with den's closing exact step (train/refine_weights.h), whose weights exist only at the end of a fit: one
/// fit per budget up to a third of the bench's, each a point (its wall time, its training RMSE). Adds
/// out["den_refined"] and, where it reached IO's final RMSE, out["den_refined_time_ratio"].
void add_den_refined(const ConvergenceArgs& a, double io_final, nlohmann::json& out) {
  const auto pc = load_prepared_capture(RunOptions().data(a.data).n_c(a.n_c).trainer(TrainerOptions().seed(a.seed)));
  nlohmann::json refined = nlohmann::json::array();
  nlohmann::json refined_time = nullptr;
  for (const double budget : budgets_up_to(a.seconds / 3)) {
    std::cerr << "convergence: den with the refined weights for " << budget << " s ...\n";
    auto j = run_fit(RunOptions()
                         .data(a.data)
                         .n_c(a.n_c)
                         .io_start(0)  // DEN's optimisation and the closing step, without IO's tables
                         .trainer(TrainerOptions().epochs(1000000).seconds(budget).seed(a.seed).light_holdout(0))
                         .progress(false),
                     pc);
    const double rmse = j.at("rmse").get<double>(), seconds = j.at("seconds").get<double>();
    refined.push_back({{"budget_s", budget}, {"seconds", seconds}, {"rmse", rmse}, {"epochs", j.at("epochs")},
                       {"refine_weights", j.value("refine_weights", nlohmann::json())}});
    if (refined_time.is_null() && rmse <= io_final) refined_time = seconds;
  }
  out["den_refined"] = {{"fits", refined}, {"time_to_io_final_s", refined_time}};
  if (!refined_time.is_null() && out["io"]["seconds"].get<double>() > 0)
    out["den_refined_time_ratio"] = refined_time.get<double>() / out["io"]["seconds"].get<double>();
}

/// The curves' fits by method name: IO, DEN and RDEN as the paper's Fig. 4 runs them.
std::map<std::string, nlohmann::json> convergence_fits(const ConvergenceArgs& a) {
  std::map<std::string, nlohmann::json> runs;
  for (const Method m : {Method::Io, Method::Den, Method::Rden}) {
    const std::string method = method_name(m);
    std::cerr << "convergence: " << method << " for up to " << a.seconds << " s ...\n";
    auto j = run_fit(RunOptions()
                         .data(a.data)
                         .method(m)
                         .n_c(a.n_c)
                         .refine_weights(false)  // the curve is DEN's training; den_refined adds the closing step
                         .io_start(0)            // DEN's own optimisation from the k-means start (the paper's Fig. 4)
                         .trainer(TrainerOptions().epochs(1000000).seconds(a.seconds).seed(a.seed).light_holdout(0))  // the paper's loss
                         .progress(false));
    runs[method] = j;
    std::cerr << "  " << method << ": " << j.at("psnr_db").get<double>() << " dB train, "
              << j.at("trace").size() << " curve points, " << j.at("seconds").get<double>() << " s ("
              << j.at("stop_reason").get<std::string>() << ")\n";
  }
  return runs;
}

/// A curve's title: the method's name in capitals (DEN, RDEN, IO).
std::string curve_label(Method m) {
  std::string label = method_name(m);
  for (auto& ch : label) ch = static_cast<char>(std::toupper(static_cast<unsigned char>(ch)));
  return label;
}

void run_convergence(const ConvergenceArgs& a, const GlobalOptions& global) {
  apply_threads(global);
  fs::create_directories(a.out);
  auto runs = convergence_fits(a);
  const auto csv_path = (fs::path(a.out) / "convergence.csv").string();
  {
    std::ofstream csv(csv_path);
    csv.precision(9);
    csv << "method,seconds,rmse\n";
    for (const auto& [method, j] : runs)
      for (const auto& p : j.at("trace")) csv << method << "," << p[0].get<double>() << "," << std::sqrt(p[1].get<double>()) << "\n";
    TORCH_CHECK(csv.good(), "cannot write ", csv_path);
  }
  std::vector<PlotSeries> series;
  for (const Method m : {Method::Den, Method::Rden, Method::Io})
    series.push_back({curve_label(m), csv_path, 2, 3, 1, method_name(m)});
  const auto why = plot_png((fs::path(a.out) / "convergence.png").string(), series,
                            {"Training RMSE against time: " + runs["den"].at("data").get<std::string>(),
                             "seconds", "training RMSE", true, false});
  if (!why.empty()) std::cerr << "convergence: no PNG: " << why << "\n";

  const auto& io_trace = runs["io"].at("trace");
  TORCH_CHECK(!io_trace.empty(), "convergence: IO recorded no curve");
  const double io_final = std::sqrt(io_trace.back()[1].get<double>());
  nlohmann::json out;
  for (const std::string method : {"den", "rden"}) {
    const auto& t = runs[method].at("trace");
    out[method] = {{"final_rmse", t.empty() ? nlohmann::json(nullptr) : nlohmann::json(std::sqrt(t.back()[1].get<double>()))},
                   {"time_to_io_final_s", time_to(t, io_final)},
                   {"epochs", runs[method].at("epochs")},
                   {"psnr_db", runs[method].at("psnr_db")}};
  }
  out["io"] = {{"final_rmse", io_final},
               {"seconds", time_to(io_trace, io_final)},
               {"iterations", runs["io"].at("epochs")},
               {"stop_reason", runs["io"].at("stop_reason")},
               {"psnr_db", runs["io"].at("psnr_db")}};
  const auto& den_t = out["den"]["time_to_io_final_s"];
  if (!den_t.is_null() && out["io"]["seconds"].get<double>() > 0)
    out["den_time_ratio"] = den_t.get<double>() / out["io"]["seconds"].get<double>();
  add_den_refined(a, io_final, out);
  out["data"] = runs["den"].at("data");
  out["threads"] = at::get_num_threads();
  out["budget_s"] = a.seconds;
  out["csv"] = csv_path;
  std::cout << out.dump() << std::endl;
}
}  // namespace

void add_convergence_bench(CLI::App& bench, const GlobalOptions& global) {
  auto a = std::make_shared<ConvergenceArgs>();
  auto* cmd = bench.add_subcommand("convergence", "Training RMSE against time of DEN, RDEN and IO (paper Fig. 4)");
  cmd->add_option("--data", a->data, "DiLiGenT folder (default: the built-in synthetic capture)");
  cmd->add_option("--seconds", a->seconds, "time budget of each method")->check(CLI::PositiveNumber);
  cmd->add_option("--out", a->out, "folder for convergence.csv and convergence.png");
  cmd->add_option("--nc", a->n_c, "number of bases (default: as den fit)")->check(CLI::NonNegativeNumber);
  cmd->add_option("--seed", a->seed, "seed");
  add_json_flag(*cmd);
  cmd->callback([a, &global] { run_convergence(*a, global); });
}

}  // namespace den::cli
