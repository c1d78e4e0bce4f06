// `den bench scale`: a data-parallel DEN fit of a large synthetic capture (default 1 M points x 100 images) in 1
// and in 2 processes on this machine, each rank a den process started with torchrun's environment on loopback
// (den spawns them itself). Per world size: seconds per epoch, every rank's peak resident memory, the all-reduce
// time per step inside the fit and in isolation; from those, a projection to 8 and 64 machines under stated
// assumptions. Each rank builds only its own shard (the rows of a 100-image synthetic capture tiled to the
// points), so memory is what a rank of a real sharded fit holds.
#include "commands.h"

#include <den/data/observation_file.h>
#include <den/data/synthetic.h>
#include <den/io/files.h>
#include <den/train/distributed/communicator.h>
#include <den/train/init.h>
#include <den/train/trainer.h>

#include <nlohmann/json.hpp>

#include <netinet/in.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <thread>

extern char** environ;

namespace den::cli {
namespace {
namespace fs = std::filesystem;

struct ScaleArgs {
  int64_t points = 1000000, images = 100, epochs = 2, n_c = 3, allreduce_repeats = 200;
  std::vector<int> world_sizes{1, 2};
  std::string out = "scale";
  std::string rank_result;  // internal: run as one rank, write its figures here
  bool stream = false;      // each rank writes its shard to an observation file and trains from it
  std::string access = "read";  // --stream: how the file is read (ObservationFile::Access)
  bool half = false;        // I, P and their terms stored in half precision
  bool json = false;        // the summary on one line
  // Projection assumptions: one rank per machine, the network's latency and bandwidth.
  double latency_us = 50, bandwidth_gb_s = 1.25;
};

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// The capture every rank tiles: a synthetic one of `images` lights, 9,812 points.
PreparedObservations base_observations(const ScaleArgs& a) {
  auto capture = make_synthetic_capture(SyntheticOptions().resolution(112).m(a.images).n_c(a.n_c).noise_sigma(0.005));
  return prepare(capture.obs, capture.brdf);
}

/// This rank's points: the base capture's rows tiled to the shard's size (point p is row p mod 9,812).
PreparedObservations shard_observations(const PreparedObservations& base, const PointShard& shard) {
  return base.select(shard.indices().remainder(base.n_p()));
}

/// The same rows written to an observation file range by range (never all in memory), then opened as --access
/// says.
std::shared_ptr<ObservationFile> shard_file(const PreparedObservations& base, const PointShard& shard,
                                            const std::string& path, const ScaleArgs& a) {
  ObservationFileWriter writer(path, shard.size(), base.select(torch::zeros({1}, torch::kInt64)), a.half);
  for (int64_t s = shard.begin; s < shard.end; s += base.n_p()) {
    auto rows = torch::arange(s, std::min(shard.end, s + base.n_p()), torch::kInt64).remainder(base.n_p());
    writer.append(base.select(rows));
  }
  writer.finish();
  return ObservationFile::open(path, a.access == "map" ? ObservationFile::Access::Map : ObservationFile::Access::Read);
}

/// The all-reduce of one step's buffer (the optimiser's parameters and 4 values, float64) alone: median seconds.
double allreduce_alone(const Communicator& comm, int64_t values, int64_t repeats) {
  auto buffer = torch::zeros({values}, torch::kFloat64);
  std::vector<double> t;
  comm.barrier();
  for (int64_t k = 0; k < repeats; ++k) {
    const auto t0 = std::chrono::steady_clock::now();
    comm.sum(buffer);
    t.push_back(seconds_since(t0));
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

/// One rank: build the shard, start from k-means over all ranks, train `epochs`, write the figures.
void run_rank(const ScaleArgs& a) {
  const auto comm = Communicator::from_process(CommunicatorOptions().timeout_seconds(600));
  const auto t0 = std::chrono::steady_clock::now();
  DataParallel par;
  par.communicator = comm;
  par.shard = PointShard::of(a.points, comm.rank(), comm.world_size());
  par.data_hash = "bench-scale";  // the same on every rank (no checkpoint)
  std::shared_ptr<ObservationSource> source;
  PreparedObservations in_memory;
  {
    const auto base = base_observations(a);
    if (a.stream) {
      source = shard_file(base, par.shard, a.rank_result + ".denobs", a);
    } else if (a.half) {
      source = std::make_shared<HalfObservations>(shard_observations(base, par.shard));
    } else {
      in_memory = shard_observations(base, par.shard);
      source = std::make_shared<InMemoryObservations>(in_memory);
    }
  }
  const auto& data = *source;
  const double build_s = seconds_since(t0);
  torch::manual_seed(0);
  Den model(TabulatedSvbrdf::neutral(a.n_c, data.channels(), data.options()));
  auto init = initialise_basis(data, a.n_c, 0.04, InitOptions().parallel(par));
  model->set_basis(init.B);
  const double init_s = seconds_since(t0) - build_s;
  auto r = fit(model, data, TrainerOptions().epochs(a.epochs).seconds(0).parallel(par));
  if (a.stream) fs::remove(a.rank_result + ".denobs");
  int64_t values = model->rp->B.numel() + 4;
  for (const auto& p : model->encoder->parameters()) values += p.numel();
  const double alone = comm.distributed() ? allreduce_alone(comm, values, a.allreduce_repeats) : 0.0;
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  nlohmann::json epochs = nlohmann::json::array();
  for (size_t k = 0; k < r.history.size(); ++k)
    epochs.push_back(r.history[k].seconds - (k > 0 ? r.history[k - 1].seconds : 0.0));
  nlohmann::json j = {{"rank", comm.rank()},           {"world_size", comm.world_size()},
                      {"points", par.shard.size()},     {"images", data.m()},
                      {"threads", at::get_num_threads()}, {"build_s", build_s},
                      {"init_s", init_s},               {"epoch_s", epochs},
                      {"steps", r.steps},               {"allreduce_in_fit_s", r.allreduce_seconds},
                      {"allreduce_alone_s", alone},     {"allreduce_values", values},
                      {"psnr_db", r.psnr_db},           {"peak_rss_mb", static_cast<double>(ru.ru_maxrss) / 1024.0},
                      {"stream", a.stream}, {"access", a.access}, {"half", a.half}};
  write_file_atomically(a.rank_result, j.dump(1));
}

int free_port() {
  const int s = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::bind(s, reinterpret_cast<sockaddr*>(&addr), sizeof addr);
  socklen_t len = sizeof addr;
  ::getsockname(s, reinterpret_cast<sockaddr*>(&addr), &len);
  ::close(s);
  return ntohs(addr.sin_port);
}

/// `world` ranks of this program (torchrun's environment on loopback, cores shared), waited for; their figures.
std::vector<nlohmann::json> run_world(const ScaleArgs& a, int world) {
  const int port = free_port();
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  std::vector<pid_t> pids;
  std::vector<std::string> results;
  for (int r = 0; r < world; ++r) {
    results.push_back((fs::path(a.out) / ("rank_" + std::to_string(world) + "_" + std::to_string(r) + ".json")).string());
    std::vector<std::string> args{"/proc/self/exe", "--threads", std::to_string(std::max(1, cores / world)),
                                  "bench", "scale", "--points", std::to_string(a.points), "--images",
                                  std::to_string(a.images), "--epochs", std::to_string(a.epochs), "--nc",
                                  std::to_string(a.n_c), "--rank-result", results.back()};
    if (a.stream) args.insert(args.end(), {"--stream", "--access", a.access});
    if (a.half) args.push_back("--half-observations");
    std::vector<std::string> env{"MASTER_ADDR=127.0.0.1", "MASTER_PORT=" + std::to_string(port),
                                 "WORLD_SIZE=" + std::to_string(world), "RANK=" + std::to_string(r),
                                 "LOCAL_RANK=" + std::to_string(r), "LOCAL_WORLD_SIZE=" + std::to_string(world)};
    for (char** e = environ; *e; ++e) {
      const std::string entry = *e, name = entry.substr(0, entry.find('='));
      if (name != "MASTER_ADDR" && name != "MASTER_PORT" && name != "WORLD_SIZE" && name != "RANK" &&
          name != "LOCAL_RANK" && name != "LOCAL_WORLD_SIZE")
        env.push_back(entry);
    }
    std::vector<char*> argv, envp;
    for (auto& s : args) argv.push_back(s.data());
    for (auto& s : env) envp.push_back(s.data());
    argv.push_back(nullptr);
    envp.push_back(nullptr);
    pid_t pid = -1;
    TORCH_CHECK(posix_spawn(&pid, "/proc/self/exe", nullptr, nullptr, argv.data(), envp.data()) == 0,
                "den bench scale: cannot start rank ", r);
    pids.push_back(pid);
  }
  for (int r = 0; r < world; ++r) {
    int status = 0;
    ::waitpid(pids[r], &status, 0);
    TORCH_CHECK(WIFEXITED(status) && WEXITSTATUS(status) == 0, "den bench scale: rank ", r, " of ", world,
                " failed (status ", status, "); its error is above");
  }
  std::vector<nlohmann::json> out;
  for (const auto& path : results) {
    std::ifstream in(path);
    out.push_back(nlohmann::json::parse(in));
  }
  return out;
}

/// Steady epoch time (the last epoch; the first warms the allocator) of the slowest rank.
double epoch_seconds(const std::vector<nlohmann::json>& ranks) {
  double s = 0;
  for (const auto& r : ranks) s = std::max(s, r.at("epoch_s").back().get<double>());
  return s;
}

/// Ring all-reduce of `bytes` over `machines`: 2 (W - 1) messages of latency and 2 (W - 1) / W of the buffer
/// through each link (the Gloo ring's cost model).
double ring_allreduce_s(int64_t machines, double bytes, double latency_s, double bandwidth_b_s) {
  if (machines <= 1) return 0.0;
  const double w = static_cast<double>(machines);
  return 2.0 * (w - 1.0) * latency_s + 2.0 * (w - 1.0) / w * bytes / bandwidth_b_s;
}

void run_scale(const ScaleArgs& a, const GlobalOptions& global) {
  apply_threads(global);
  if (!a.rank_result.empty()) return run_rank(a);
  fs::create_directories(a.out);
  nlohmann::json runs = nlohmann::json::array();
  double one_epoch = 0, steps = 0, values = 0;
  for (int world : a.world_sizes) {
    std::cerr << "scale: " << a.points << " points x " << a.images << " images on " << world << " process(es) ...\n";
    auto ranks = run_world(a, world);
    const double e = epoch_seconds(ranks);
    double in_fit = 0, alone = 0, rss_total = 0;
    nlohmann::json rss = nlohmann::json::array();
    for (const auto& r : ranks) {
      in_fit = std::max(in_fit, r.at("allreduce_in_fit_s").get<double>() / std::max<int64_t>(1, r.at("steps")));
      alone = std::max(alone, r.at("allreduce_alone_s").get<double>());
      rss.push_back(r.at("peak_rss_mb"));
      rss_total += r.at("peak_rss_mb").get<double>();
    }
    if (world == 1) one_epoch = e;
    steps = ranks[0].at("steps").get<double>() / static_cast<double>(a.epochs);
    values = ranks[0].at("allreduce_values").get<double>();
    runs.push_back({{"world_size", world}, {"epoch_s", e}, {"steps_per_epoch", steps},
                    {"psnr_db", ranks[0].at("psnr_db")},
                    {"allreduce_per_step_in_fit_s", in_fit}, {"allreduce_alone_s", alone},
                    {"peak_rss_mb", rss}, {"peak_rss_total_mb", rss_total}, {"ranks", ranks}});
    std::cerr << "  " << e << " s per epoch; all-reduce " << 1e3 * in_fit << " ms per step in the fit, "
              << 1e3 * alone << " ms alone; peak RSS " << rss.dump() << " MB\n";
  }
  // Projection: one rank per machine of this machine's speed, the points split evenly. Two global batches: the
  // fit's 1024 points (each machine trains 1024 / W of them per step: the step count stays, the all-reduce's
  // latency grows with W), and 1024 W points (a machine's share stays 1024: W times fewer steps). Balanced
  // ranks, and with the per-step wait for the slowest rank measured here at 2 ranks (in-fit minus alone).
  const double bytes = 8.0 * values, lat = a.latency_us * 1e-6, bw = a.bandwidth_gb_s * 1e9;
  double wait = 0;
  for (const auto& r : runs)
    if (r.at("world_size").get<int>() > 1)
      wait = std::max(0.0, r.at("allreduce_per_step_in_fit_s").get<double>() - r.at("allreduce_alone_s").get<double>());
  nlohmann::json projection = nlohmann::json::array();
  for (int64_t machines : {1, 2, 8, 64}) {
    const double w = static_cast<double>(machines), compute = one_epoch / w;
    const double ring = ring_allreduce_s(machines, bytes, lat, bw), wait_w = machines > 1 ? wait : 0.0;
    const double scaled_steps = steps / w;
    projection.push_back({{"machines", machines}, {"compute_s", compute},
                          {"epoch_s", compute + steps * ring}, {"epoch_with_wait_s", compute + steps * (ring + wait_w)},
                          {"epoch_batch_x_machines_s", compute + scaled_steps * ring},
                          {"epoch_batch_x_machines_with_wait_s", compute + scaled_steps * (ring + wait_w)},
                          {"allreduce_per_step_s", ring}, {"points_per_machine", a.points / machines}});
  }
  nlohmann::json j = {{"points", a.points}, {"images", a.images}, {"epochs", a.epochs}, {"stream", a.stream},
                      {"access", a.access}, {"half", a.half}, {"runs", runs},
                      {"projection", projection},
                      {"assumptions",
                       {{"one_rank_per_machine", "each machine as fast as one process with all of this machine's cores"},
                        {"latency_us", a.latency_us}, {"bandwidth_gb_s", a.bandwidth_gb_s},
                        {"allreduce_bytes", bytes}, {"model", "ring all-reduce: 2 (W-1) latency + 2 (W-1)/W bytes / bandwidth per step"},
                        {"wait_per_step_s", wait},
                        {"batch", "epoch_s: the global batch stays 1024 points (1024 / W per machine per step); "
                                  "epoch_batch_x_machines_s: 1024 points per machine per step, W times fewer steps"}}}};
  write_file_atomically((fs::path(a.out) / "scale.json").string(), j.dump(1));
  std::cout << nlohmann::json({{"runs", [&] {
                                 nlohmann::json r = nlohmann::json::array();
                                 for (const auto& x : runs) {
                                   auto y = x;
                                   y.erase("ranks");
                                   r.push_back(y);
                                 }
                                 return r;
                               }()},
                               {"projection", projection}})
                   .dump(a.json ? -1 : 1)
            << std::endl;
}
}  // namespace

void add_scale_bench(CLI::App& bench, const GlobalOptions& global) {
  auto a = std::make_shared<ScaleArgs>();
  auto* cmd = bench.add_subcommand("scale", "A data-parallel fit of a large synthetic capture in 1 and 2 processes");
  cmd->add_option("--points", a->points, "points of the capture")->check(CLI::PositiveNumber);
  cmd->add_option("--images", a->images, "images (lights)")->check(CLI::Range(1, 100000));
  cmd->add_option("--epochs", a->epochs, "epochs of each fit (the last one is timed)")->check(CLI::PositiveNumber);
  cmd->add_option("--nc", a->n_c, "bases")->check(CLI::Range(1, 64));
  cmd->add_option("--world-sizes", a->world_sizes, "process counts to run");
  cmd->add_option("--latency-us", a->latency_us, "projection: network latency per message (microseconds)");
  cmd->add_option("--bandwidth-gb-s", a->bandwidth_gb_s, "projection: network bandwidth (GB/s)");
  cmd->add_option("--out", a->out, "folder for scale.json and each rank's figures");
  cmd->add_flag("--stream", a->stream,
                "each rank writes its shard to an observation file (in --out) and trains from it");
  cmd->add_option("--access", a->access, "--stream: read the file's records with pread, or map it")
      ->check(CLI::IsMember({"read", "map"}));
  cmd->add_flag("--half-observations", a->half,
                "store I, P and their terms in half precision (in memory or in the file)");
  refuse_renamed(*cmd, "--half", "--half-observations", false);
  add_json_flag(*cmd, a->json);
  cmd->add_option("--rank-result", a->rank_result, "internal: run as one rank and write its figures here")
      ->group("");
  cmd->callback([a, &global] { run_scale(*a, global); });
}

}  // namespace den::cli
