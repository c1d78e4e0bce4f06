#pragma once
// The den program's subcommands: each file adds one to the CLI11 app.
#include <CLI/CLI.hpp>

#include <string>
#include <vector>

namespace den::cli {

/// Options every subcommand shares.
struct GlobalOptions {
  int threads = 0;  ///< 0: all cores
};

void add_fit_command(CLI::App& app, const GlobalOptions& global);
void add_gradcheck_command(CLI::App& app, const GlobalOptions& global);
void add_bench_command(CLI::App& app, const GlobalOptions& global);
void add_eval_command(CLI::App& app, const GlobalOptions& global);
void add_relight_command(CLI::App& app, const GlobalOptions& global);
void add_export_command(CLI::App& app, const GlobalOptions& global);
void add_synth_command(CLI::App& app, const GlobalOptions& global);

// The `bench` sub-subcommands beyond `backward`, each in its own file.
void add_convergence_bench(CLI::App& bench, const GlobalOptions& global);
void add_trade_bench(CLI::App& bench, const GlobalOptions& global);
void add_normal_noise_bench(CLI::App& bench, const GlobalOptions& global);
void add_gather_bench(CLI::App& bench, const GlobalOptions& global);
void add_envmap_bench(CLI::App& bench, const GlobalOptions& global);
void add_relight_bench(CLI::App& bench, const GlobalOptions& global);
void add_shadows_bench(CLI::App& bench, const GlobalOptions& global);
void add_frontier_bench(CLI::App& bench, const GlobalOptions& global);
void add_epoch_bench(CLI::App& bench, const GlobalOptions& global);
void add_scale_bench(CLI::App& bench, const GlobalOptions& global);

/// The command as typed: "den fit", "den bench relight".
std::string command_path(const CLI::App& cmd);
/// Refuse a flag's old spelling on `cmd`: hidden from --help, and using it ends the parse with exit status 2 and
/// "den <command>: <old_name> was renamed <new_name>". `takes_value`: the old spelling took a value.
void refuse_renamed(CLI::App& cmd, const std::string& old_name, const std::string& new_name, bool takes_value = true);
/// --json on a command whose result is JSON already: accepted, the output stays the same.
void add_json_flag(CLI::App& cmd);
/// --json: print the result as one JSON line on stdout instead of the command's own output.
void add_json_flag(CLI::App& cmd, bool& json);

/// Apply --threads (at::set_num_threads; LibTorch here starts at 1 thread unless told).
void apply_threads(const GlobalOptions& global);
/// The benches' budgets: 5, 10, 20, 50, 100, 200, ... up to and including `top` (bench_frontier.cpp).
std::vector<double> budgets_up_to(double top);

}  // namespace den::cli
