// `den bench trade`: the speed/accuracy trade table. Each row is one `den fit` run as a child process with one
// setting changed from the default (so its peak resident memory is its own, read from wait4), on the same
// object, threads and time budget: seconds per epoch, peak RSS, final training and held-out PSNR.
// The co-located simplification needs a co-located rig, which DiLiGenT is not: its two rows run on the
// built-in co-located synthetic capture, with and without the simplification.
#include "commands.h"

#include <den/train/app/run.h>

#include <nlohmann/json.hpp>

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

namespace den::cli {
namespace {
namespace fs = std::filesystem;

struct TradeArgs {
  std::string data, out;
  double seconds = 60;
  bool json = false;
};

struct ChildResult {
  std::string out;
  int status = -1;
  double max_rss_mb = 0;
};

/// Run this program with `args`, capturing stdout; stderr passes through. Peak RSS from wait4.
ChildResult run_self(const std::vector<std::string>& args) {
  int fd[2];
  TORCH_CHECK(pipe(fd) == 0, "bench trade: pipe failed");
  const pid_t pid = fork();
  TORCH_CHECK(pid >= 0, "bench trade: fork failed");
  if (pid == 0) {
    dup2(fd[1], 1);
    close(fd[0]);
    close(fd[1]);
    std::vector<char*> argv;
    static std::string self = fs::read_symlink("/proc/self/exe").string();
    argv.push_back(self.data());
    for (const auto& s : args) argv.push_back(const_cast<char*>(s.c_str()));
    argv.push_back(nullptr);
    execv(self.c_str(), argv.data());
    _exit(127);
  }
  close(fd[1]);
  ChildResult r;
  char buf[4096];
  ssize_t n;
  while ((n = read(fd[0], buf, sizeof buf)) > 0) r.out.append(buf, static_cast<size_t>(n));
  close(fd[0]);
  struct rusage ru {};
  int status = 0;
  wait4(pid, &status, 0, &ru);
  r.status = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.max_rss_mb = static_cast<double>(ru.ru_maxrss) / 1024.0;  // Linux: kilobytes
  return r;
}

struct Row {
  std::string name, data;
  std::vector<std::string> flags;
};

std::string fixed(double v, int digits) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(digits);
  os << v;
  return os.str();
}

/// The first row's name: den fit's defaults (the library's RunOptions) that the other rows change.
std::string default_row_name() {
  const RunOptions run;
  const auto& brdf = run.brdf();
  std::ostringstream os;
  os << "default: " << (run.exact_shadowing() ? "exact" : "Eq. 11") << " backward, "
     << (run.dtype() == torch::kFloat64 ? "float64" : "float32") << ", n_s " << brdf.n_s() << ", S and F "
     << (brdf.shadowing() && brdf.fresnel() ? "on" : "not both on") << ", batch " << run.trainer().batch_size()
     << ", light hold-out " << run.trainer().light_holdout();
  return os.str();
}

void run_trade(const TradeArgs& a, const GlobalOptions& global) {
  const std::string threads = std::to_string(global.threads > 0 ? global.threads : 0);
  std::vector<Row> rows{
      {default_row_name(), a.data, {}},
      {"light hold-out off (the paper's loss)", a.data, {"--light-holdout", "0"}},
      {"exact gradient (autograd through S)", a.data, {"--exact-shadowing"}},
      {"float64", a.data, {"--dtype", "float64"}},
      {"observations in half precision (I, P and their terms)", a.data, {"--half-observations"}},
      {"n_s 30", a.data, {"--n-s", "30"}},
      {"n_s 180", a.data, {"--n-s", "180"}},
      {"shadowing off", a.data, {"--no-shadowing"}},
      {"Fresnel off", a.data, {"--no-fresnel"}},
      {"shadowing and Fresnel off", a.data, {"--no-shadowing", "--no-fresnel"}},
      {"batch 256", a.data, {"--batch-size", "256"}},
      {"batch 4096", a.data, {"--batch-size", "4096"}},
      {"co-located rig: general model", "builtin:colocated", {"--general-model"}},
      {"co-located rig: co-located simplification", "builtin:colocated", {}},
  };
  nlohmann::json table = nlohmann::json::array();
  std::ostringstream md;
  md << "| setting | data | s / epoch | epochs | peak RSS (MB) | train PSNR (dB) | held-out PSNR (dB) |\n"
     << "|---|---|---|---|---|---|---|\n";
  for (const auto& row : rows) {
    std::vector<std::string> args{"--threads", threads, "fit", "--json", "--no-progress", "--epochs", "1000000",
                                  "--seconds", fixed(a.seconds, 3)};
    if (!row.data.empty()) {
      args.push_back("--data");
      args.push_back(row.data);
    }
    for (const auto& f : row.flags) args.push_back(f);
    std::cerr << "trade: " << row.name << " ...\n";
    auto r = run_self(args);
    TORCH_CHECK(r.status == 0, "bench trade: the row '", row.name, "' failed (exit ", r.status, ")");
    auto j = nlohmann::json::parse(r.out.substr(r.out.find('{')));
    const double epochs = j.at("epochs").get<double>();
    const double spe = j.at("seconds").get<double>() / std::max(1.0, epochs);
    nlohmann::json e = {{"setting", row.name},
                        {"data", j.at("data")},
                        {"flags", row.flags},
                        {"seconds_per_epoch", spe},
                        {"epochs", j.at("epochs")},
                        {"seconds", j.at("seconds")},
                        {"peak_rss_mb", r.max_rss_mb},
                        {"psnr_db", j.at("psnr_db")},
                        {"psnr_test_db", j.at("psnr_test_db")}};
    table.push_back(e);
    md << "| " << row.name << " | " << j.at("data").get<std::string>() << " | " << fixed(spe, 3) << " | "
       << j.at("epochs").get<int64_t>() << " | " << fixed(r.max_rss_mb, 0) << " | "
       << fixed(j.at("psnr_db").get<double>(), 2) << " | "
       << (j.at("psnr_test_db").is_null() ? std::string("-") : fixed(j.at("psnr_test_db").get<double>(), 2)) << " |\n";
    std::cerr << "  " << fixed(spe, 3) << " s/epoch, " << fixed(r.max_rss_mb, 0) << " MB, "
              << fixed(j.at("psnr_db").get<double>(), 2) << " dB\n";
  }
  nlohmann::json out = {{"budget_s", a.seconds}, {"threads", at::get_num_threads()}, {"rows", table}};
  std::cerr << "\n" << md.str();
  if (!a.out.empty()) {
    fs::create_directories(a.out);
    std::ofstream(fs::path(a.out) / "trade.md") << md.str();
    std::ofstream(fs::path(a.out) / "trade.json") << out.dump(1);
  }
  std::cout << (a.json ? out.dump() : md.str()) << std::endl;
}
}  // namespace

void add_trade_bench(CLI::App& bench, const GlobalOptions& global) {
  auto a = std::make_shared<TradeArgs>();
  auto* cmd = bench.add_subcommand("trade", "The speed/accuracy trade table: one den fit per setting");
  cmd->add_option("--data", a->data, "DiLiGenT folder (default: the built-in synthetic capture)");
  cmd->add_option("--seconds", a->seconds, "time budget of each row")->check(CLI::PositiveNumber);
  cmd->add_option("--out", a->out, "folder for trade.md and trade.json");
  add_json_flag(*cmd, a->json);
  cmd->callback([a, &global] {
    apply_threads(global);
    run_trade(*a, global);
  });
}

}  // namespace den::cli
