// Data-parallel fits over c10d (train/distributed): two ranks, here threads of this process each joining a Gloo
// group over loopback, train the tables of one process with the same global batches and seed (float64, to a
// stated tolerance), start from its k-means B*, and hold the same B* after every step; through the den program,
// two ranks started with torchrun's environment write what one process writes, and a rank that dies or hangs is
// reported by the other within the timeout, with a checkpoint that resumes; two hosts with network stacks of
// their own (network namespaces joined by a veth link) run torchrun's multi-node form and write what one
// process writes.
#include "process_support.h"
#include "test_support.h"

#include <den/data/synthetic.h>
#include <den/train/app/run.h>
#include <den/train/baselines/acls.h>
#include <den/train/baselines/dsc.h>
#include <den/train/baselines/io.h>
#include <den/train/distributed/communicator.h>
#include <den/train/init.h>
#include <den/train/trainer.h>
#include <den/util/blas.h>

#include <netinet/in.h>
#include <sys/socket.h>

#include <csignal>
#include <cstdio>
#include <future>
#include <mutex>
#include <thread>

namespace {
namespace fs = std::filesystem;

/// A TCP port free at the moment of asking (the kernel's pick for port 0).
int free_port() {
  const int s = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  ::bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  ::getsockname(s, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(s);
  return ntohs(a.sin_port);
}

den::LaunchEnvironment loopback(int rank, int world_size, int port) {
  den::LaunchEnvironment e;
  e.rank = rank;
  e.world_size = world_size;
  e.local_rank = rank;
  e.local_world_size = world_size;
  e.master_addr = "127.0.0.1";
  e.master_port = port;
  return e;
}

/// `body(communicator)` on each of `world_size` ranks, each a thread joined to one loopback group.
template <class F>
std::vector<typename std::invoke_result<F, const den::Communicator&>::type> on_ranks(int world_size, F body,
                                                                                     double timeout_s = 60) {
  const int port = free_port();
  using R = typename std::invoke_result<F, const den::Communicator&>::type;
  std::vector<std::future<R>> futures;
  for (int r = 0; r < world_size; ++r)
    futures.push_back(std::async(std::launch::async, [=] {
      auto comm = den::Communicator::join(loopback(r, world_size, port),
                                          den::CommunicatorOptions().timeout_seconds(timeout_s).hostname("127.0.0.1"));
      return body(comm);
    }));
  std::vector<R> out;
  std::string errors;
  for (int r = 0; r < world_size; ++r) {
    try {
      out.push_back(futures[r].get());
    } catch (const std::exception& e) {
      errors += "rank " + std::to_string(r) + ": " + e.what() + "\n";
    }
  }
  if (!errors.empty()) throw std::runtime_error(errors);
  return out;
}

struct Problem {
  den::PreparedObservations data;
  int64_t n_c = 3;
  double f0 = 0.04;
};

/// A small float64 synthetic capture (the points of a 28 x 28 normal map, 20 lights, 3 bases).
const Problem& problem() {
  static const Problem p = [] {
    Problem p;
    auto cap = den::make_synthetic_capture(
        den::SyntheticOptions().resolution(28).m(20).dtype(torch::kFloat64).noise_sigma(0.01).seed(3));
    p.data = den::prepare(cap.obs, cap.brdf);
    return p;
  }();
  return p;
}

den::Den new_model(const Problem& p, const torch::Tensor& B) {
  static std::mutex global_generator;  // the ranks are threads here: one at a time seeds and draws
  std::lock_guard<std::mutex> lock(global_generator);
  torch::manual_seed(7);  // the encoder's Glorot initialisation: the same on every rank
  den::Den model(den::TabulatedSvbrdf::neutral(p.n_c, p.data.channels(), p.data.terms.options, p.f0));
  model->to(torch::kFloat64);
  model->set_basis(B);
  return model;
}

/// Rank c's part of problem(): its communicator and its block of the points.
den::DataParallel parallel_of(const den::Communicator& c) {
  den::DataParallel par;
  par.communicator = c;
  par.shard = den::PointShard::of(problem().data.n_p(), c.rank(), c.world_size());
  return par;
}

den::TrainerOptions short_run() {
  return den::TrainerOptions().epochs(3).seconds(0).batch_size(96).seed(11).smoothness(0.01);
}

struct RankRun {
  torch::Tensor B, encoder, init_B, z_some;
  den::FitResult result;
};

torch::Tensor flat_encoder(den::Den& model) {
  std::vector<torch::Tensor> v;
  for (const auto& p : model->encoder->parameters()) v.push_back(p.detach().reshape(-1));
  return torch::cat(v);
}

/// One rank's fit of its shard (world_size 1: all of it), from its own k-means start.
RankRun fit_shard(const den::Communicator& comm, den::TrainerOptions options) {
  const auto& p = problem();
  den::DataParallel par;
  par.communicator = comm;
  par.data_hash = den::hash_observations(p.data);
  par.shard = den::PointShard::of(p.data.n_p(), comm.rank(), comm.world_size());
  auto mine = comm.distributed() ? p.data.select(par.shard.indices()) : p.data;
  auto init = den::initialise_basis(mine, p.n_c, p.f0, den::InitOptions().seed(2).parallel(par));
  auto model = new_model(p, init.B);
  RankRun run;
  run.init_B = init.B.clone();
  options.parallel(par);
  run.result = den::fit(model, mine, options);
  run.B = model->rp->B.detach().clone();
  run.encoder = flat_encoder(model);
  return run;
}

double max_rel(const torch::Tensor& a, const torch::Tensor& b) {
  return ((a - b).abs().max() / b.abs().max().clamp_min(1e-300)).item<double>();
}

class DataParallel : public ::testing::Test {
 protected:
  void SetUp() override { den::limit_blas_threads(); }
};

TEST_F(DataParallel, PointShardsCoverEveryPointOnceInRankOrder) {
  for (int64_t total : {0, 1, 5, 576, 1001})
    for (int world : {1, 2, 3, 7}) {
      int64_t next = 0, smallest = total, largest = 0;
      for (int r = 0; r < world; ++r) {
        auto s = den::PointShard::of(total, r, world);
        EXPECT_EQ(s.begin, next) << total << " points, rank " << r << " of " << world;
        EXPECT_EQ(s.indices().numel(), s.size());
        next = s.end;
        smallest = std::min(smallest, s.size());
        largest = std::max(largest, s.size());
      }
      EXPECT_EQ(next, total);
      EXPECT_LE(largest - smallest, 1);
    }
}

TEST_F(DataParallel, CollectivesSumMaxAndGatherOverTheRanks) {
  auto got = on_ranks(3, [](const den::Communicator& c) {
    auto s = torch::full({4}, static_cast<double>(c.rank() + 1), torch::kFloat64);
    c.sum(s);
    auto m = torch::full({2}, static_cast<int64_t>(10 * c.rank()), torch::kInt64);
    c.max(m);
    auto rows = c.all_gather_rows(torch::full({c.rank() + 1, 2}, static_cast<double>(c.rank()), torch::kFloat64));
    return std::make_tuple(s, m, rows);
  });
  for (const auto& [s, m, rows] : got) {
    EXPECT_TRUE(torch::equal(s, torch::full({4}, 6.0, torch::kFloat64)));
    EXPECT_TRUE(torch::equal(m, torch::full({2}, int64_t{20}, torch::kInt64)));
    EXPECT_TRUE(torch::equal(rows, torch::tensor({0., 0., 1., 1., 1., 1., 2., 2., 2., 2., 2., 2.},
                                                 torch::kFloat64).view({6, 2})));
  }
}

TEST_F(DataParallel, RanksThatLoadedOtherDataAreRefused) {
  auto errors = on_ranks(2, [](const den::Communicator& c) {
    try {
      c.check_same(c.rank() == 0 ? 42 : 43, "the capture's hash");
    } catch (const c10::Error& e) {
      return std::string(e.what_without_backtrace());
    }
    return std::string();
  });
  for (const auto& e : errors) {
    EXPECT_NE(e.find("the ranks disagree on the capture's hash"), std::string::npos) << e;
    EXPECT_NE(e.find("ranks 1 differ from rank 0"), std::string::npos) << e;
  }
}

TEST_F(DataParallel, KMeansStartOfTwoRanksIsTheStartOfOneProcess) {
  at::set_num_threads(1);
  const auto& p = problem();
  auto one = den::initialise_basis(p.data, p.n_c, p.f0, den::InitOptions().seed(2));
  auto ranks = on_ranks(2, [&](const den::Communicator& c) {
    den::DataParallel par;
    par.communicator = c;
    par.shard = den::PointShard::of(p.data.n_p(), c.rank(), c.world_size());
    auto r = den::initialise_basis(p.data.select(par.shard.indices()), p.n_c, p.f0,
                                   den::InitOptions().seed(2).parallel(par));
    return std::make_pair(r.B, r.labels);
  });
  // The clusters are the same points; the specular sums only add the ranks' partial sums in another order.
  EXPECT_TRUE(torch::equal(torch::cat({ranks[0].second, ranks[1].second}), one.labels));
  for (const auto& r : ranks) EXPECT_LT(max_rel(r.first, one.B), 1e-12);  // measured 1.4e-16
}

TEST_F(DataParallel, TwoRanksTrainTheTablesOfOneProcess) {
  at::set_num_threads(1);
  auto one = fit_shard(den::Communicator(), short_run());
  auto ranks = on_ranks(2, [](const den::Communicator& c) { return fit_shard(c, short_run()); });
  // Every rank steps to the same model, bit for bit (one all-reduce gives all of them the same sums).
  EXPECT_TRUE(torch::equal(ranks[0].B, ranks[1].B));
  EXPECT_TRUE(torch::equal(ranks[0].encoder, ranks[1].encoder));
  // Against one process: the same batches, hold-out pattern and steps; the gradients' sums only group the
  // points differently (float64 rounding, ~1e-16 relative per step, over 3 epochs x 9 Adam steps). Measured:
  // B* 1.8e-16, encoder 1.9e-16 of their largest values, the final loss equal; bound 1e-12.
  EXPECT_LT(max_rel(ranks[0].B, one.B), 1e-12);
  EXPECT_LT(max_rel(ranks[0].encoder, one.encoder), 1e-12);
  ASSERT_EQ(ranks[0].result.history.size(), one.result.history.size());
  for (size_t k = 0; k < one.result.history.size(); ++k)
    EXPECT_NEAR(ranks[0].result.history[k].loss / one.result.history[k].loss, 1.0, 1e-12) << "epoch " << k + 1;
  EXPECT_NEAR(ranks[1].result.loss / one.result.loss, 1.0, 1e-12);
  // The model moved (measured: by 2 % of B*'s largest value): the comparison is of trained tables.
  EXPECT_GT(max_rel(one.B, one.init_B), 1e-3);
}

TEST_F(DataParallel, ThreeRanksStepTogetherThroughBatchesWithoutTheirPoints) {
  at::set_num_threads(1);
  // 784 points in batches of 2 over three ranks: about 4 in 9 batches hold no point of a given rank.
  auto options = short_run().epochs(1).batch_size(2).light_holdout(0);
  auto one = fit_shard(den::Communicator(), options);
  auto ranks = on_ranks(3, [&](const den::Communicator& c) { return fit_shard(c, options); });
  EXPECT_TRUE(torch::equal(ranks[0].B, ranks[2].B));
  EXPECT_LT(max_rel(ranks[2].B, one.B), 1e-12);  // measured 1.2e-15 after 392 steps
}
}  // namespace

namespace {
/// A baseline's `fit(data, options)` in one process and on 2 ranks, each rank on its shard of problem() with
/// options.parallel set: the one-process fit and each rank's.
struct BaselineRuns {
  std::unique_ptr<den::FittedSvbrdf> one;
  std::vector<std::unique_ptr<den::FittedSvbrdf>> ranks;
};
template <class Fit>
BaselineRuns one_process_and_two_ranks(const den::BaselineOptions& options, Fit fit) {
  BaselineRuns runs;
  runs.one = fit(problem().data, options);
  runs.ranks = on_ranks(2, [&](const den::Communicator& c) {
    const auto par = parallel_of(c);
    auto o = options;
    return fit(problem().data.select(par.shard.indices()), o.parallel(par));
  });
  return runs;
}
}  // namespace

TEST_F(DataParallel, AclsOnTwoRanksSolvesTheTablesOfOneProcess) {
  at::set_num_threads(1);
  const auto& p = problem();
  auto options = den::BaselineOptions().n_c(3).seed(2).max_iterations(4).tolerance(0);
  const auto tables = den::AclsOptions().n_theta_h(12).n_theta_d(6);  // small tables: a quick test
  auto [one, ranks] = one_process_and_two_ranks(options, [&](const den::PreparedObservations& d,
                                                                const den::BaselineOptions& o) {
    return den::fit_acls(d, o, tables);
  });
  const auto w0 = ranks[0]->weights(), w1 = ranks[1]->weights();
  const auto tables0 = ranks[0]->state().at("tables"), tables1 = ranks[1]->state().at("tables");
  const double mse0 = ranks[0]->trace.back().mse;
  const auto it0 = ranks[0]->iterations, it1 = ranks[1]->iterations;
  EXPECT_TRUE(torch::equal(tables0, tables1));  // every rank solves the same normal equations
  EXPECT_TRUE(torch::equal(w0, w1));            // and holds every point's weights
  EXPECT_EQ(it0, 4);
  EXPECT_EQ(it1, 4);
  // Against one process: the normal equations' sums grouped by rank (float64 rounding), then the same solves.
  // Measured: tables 1.4e-14, weights 3.5e-14 of their largest values, the loss 1e-14 relative; bound 1e-9.
  EXPECT_EQ(w0.size(0), p.data.n_p());
  EXPECT_LT(max_rel(tables0, one->state().at("tables")), 1e-9);
  EXPECT_LT(max_rel(w0, one->weights()), 1e-9);
  EXPECT_NEAR(mse0 / one->trace.back().mse, 1.0, 1e-9);
}

TEST_F(DataParallel, IoOnTwoRanksSolvesTheTablesOfOneProcess) {
  at::set_num_threads(1);
  const auto& p = problem();
  auto options = den::BaselineOptions().n_c(3).seed(2).max_iterations(3).tolerance(0);
  auto [one, ranks] = one_process_and_two_ranks(options, [](const den::PreparedObservations& d,
                                                               const den::BaselineOptions& o) {
    return den::fit_io(d, o);
  });
  const auto z0 = ranks[0]->weights(), z1 = ranks[1]->weights();
  const auto B0 = ranks[0]->state().at("B"), B1 = ranks[1]->state().at("B");
  const double mse0 = ranks[0]->trace.back().mse;
  const auto it0 = ranks[0]->iterations;
  EXPECT_TRUE(torch::equal(B0, B1));
  EXPECT_TRUE(torch::equal(z0, z1));
  EXPECT_EQ(it0, one->iterations);
  EXPECT_EQ(z0.size(0), p.data.n_p());
  // The normal equations and losses summed by rank (float64 rounding), then the same solves and line searches.
  // Measured: B* 1.7e-13, z 9.4e-14 of their largest values, the loss 2.5e-13 relative; bound 1e-9.
  EXPECT_LT(max_rel(B0, one->state().at("B")), 1e-9);
  EXPECT_LT(max_rel(z0, one->weights()), 1e-9);
  EXPECT_NEAR(mse0 / one->trace.back().mse, 1.0, 1e-9);
}

TEST_F(DataParallel, DscOnTwoRanksFitsTheClustersOfOneProcess) {
  at::set_num_threads(1);
  const auto& p = problem();
  auto options = den::BaselineOptions().n_c(3).seed(2).max_iterations(3).tolerance(0);
  auto [one, ranks] = one_process_and_two_ranks(options, [](const den::PreparedObservations& d,
                                                               const den::BaselineOptions& o) {
    return den::fit_dsc(d, o);
  });
  const auto s0 = ranks[0]->state(), s1 = ranks[1]->state();
  const double mse0 = ranks[0]->trace.back().mse;
  const auto it0 = ranks[0]->iterations, it1 = ranks[1]->iterations;
  const auto s_one = one->state();
  EXPECT_EQ(it0, one->iterations);
  EXPECT_EQ(it1, it0);
  for (const auto& [key, t] : s_one) {
    ASSERT_TRUE(s0.count(key)) << key;
    EXPECT_TRUE(torch::equal(s0.at(key), s1.at(key))) << key;  // the ranks fit the same clusters
    // The clusters' sums grouped by rank (float64 rounding); the labels the same points. Measured: the loss
    // equal to the last bit on this capture.
    if (key == "labels") EXPECT_TRUE(torch::equal(s0.at(key), t)) << key;
    else EXPECT_LT(max_rel(s0.at(key).to(torch::kFloat64), t.to(torch::kFloat64)), 1e-9) << key;
  }
  EXPECT_NEAR(mse0 / one->trace.back().mse, 1.0, 1e-9);
}

#ifdef DEN_CLI_PATH
namespace {
using den::test::Child;

/// The float64 DEN (3 bases, RGB) in `out`/checkpoint.pt: its parameters, flattened into one tensor.
torch::Tensor checkpoint_parameters(const fs::path& out) {
  den::Den model(den::TabulatedSvbrdf::neutral(3, 3));
  model->to(torch::kFloat64);
  den::load_model_state((out / "checkpoint.pt").string(), model);
  std::vector<torch::Tensor> v;
  for (const auto& p : model->parameters()) v.push_back(p.detach().reshape(-1));
  return torch::cat(v);
}

nlohmann::json read_json(const fs::path& path) {
  std::ifstream in(path);
  nlohmann::json j;
  in >> j;
  return j;
}

std::vector<std::string> fit_args(const fs::path& out, int64_t epochs, const std::vector<std::string>& more = {}) {
  std::vector<std::string> a{DEN_CLI_PATH, "--threads", "1", "fit", "--out", out.string(), "--nc", "3", "--epochs",
                             std::to_string(epochs), "--seconds", "0", "--batch-size", "256", "--seed", "5",
                             "--dtype", "float64", "--no-progress"};
  a.insert(a.end(), more.begin(), more.end());
  return a;
}

/// The ranks of one den fit, each a den process started with torchrun's environment (loopback, `port`).
std::vector<Child> spawn_ranks(int world_size, int port, const std::vector<std::string>& args, const fs::path& logs) {
  std::vector<Child> ranks;
  for (int r = 0; r < world_size; ++r)
    ranks.push_back(den::test::spawn_child(
        args, (logs / ("rank" + std::to_string(r) + ".err")).string(),
        {"MASTER_ADDR=127.0.0.1", "MASTER_PORT=" + std::to_string(port), "WORLD_SIZE=" + std::to_string(world_size),
         "RANK=" + std::to_string(r), "LOCAL_RANK=" + std::to_string(r),
         "LOCAL_WORLD_SIZE=" + std::to_string(world_size)}));
  return ranks;
}

bool exited_ok(int status) { return status != -1 && WIFEXITED(status) && WEXITSTATUS(status) == 0; }

TEST_F(DataParallel, DenFitOnTwoRanksWritesWhatOneProcessWrites) {
  den::test::TempDir dir("den_dp_fit");
  const auto one = dir.path / "one", two = dir.path / "two";
  auto single = den::test::spawn_child(fit_args(one, 4), (dir.path / "one.err").string());
  ASSERT_TRUE(exited_ok(den::test::wait_child(single, 300))) << single.error_text();
  auto ranks = spawn_ranks(2, free_port(), fit_args(two, 4), dir.path);
  for (auto& r : ranks) ASSERT_TRUE(exited_ok(den::test::wait_child(r, 300))) << r.error_text();
  const auto m1 = read_json(one / "metrics.json"), m2 = read_json(two / "metrics.json");
  EXPECT_EQ(m1.at("world_size"), 1);
  EXPECT_EQ(m2.at("world_size"), 2);
  EXPECT_EQ(m2.at("n_points"), m1.at("n_points"));  // the metrics cover every rank's points
  EXPECT_EQ(m2.at("epochs"), 4);
  // float64, the same global batches: measured 2e-14 dB apart, basis.csv byte for byte the same (bounds 1e-9 dB,
  // 1e-12 of the parameters' largest value).
  for (const char* k : {"psnr_db", "psnr_test_db", "psnr_init_db"})
    EXPECT_NEAR(m2.at(k).get<double>(), m1.at(k).get<double>(), 1e-9) << k;
  EXPECT_LT(max_rel(checkpoint_parameters(two), checkpoint_parameters(one)), 1e-12);
  for (const char* f : {"model.json", "basis.csv", "weights.exr"}) EXPECT_TRUE(fs::exists(two / f)) << f;
}

TEST_F(DataParallel, DenFitBaselinesOnTwoRanksWriteWhatOneProcessWrites) {
  for (const std::string method : {"io", "acls", "dsc"}) {
    den::test::TempDir dir("den_dp_" + method);
    const auto one = dir.path / "one", two = dir.path / "two";
    auto single = den::test::spawn_child(fit_args(one, 3, {"--method", method}), (dir.path / "one.err").string());
    ASSERT_TRUE(exited_ok(den::test::wait_child(single, 300))) << single.error_text();
    auto ranks = spawn_ranks(2, free_port(), fit_args(two, 3, {"--method", method}), dir.path);
    for (auto& r : ranks) ASSERT_TRUE(exited_ok(den::test::wait_child(r, 300))) << r.error_text();
    const auto m1 = read_json(one / "metrics.json"), m2 = read_json(two / "metrics.json");
    EXPECT_EQ(m2.at("world_size"), 2) << method;
    EXPECT_EQ(m2.at("epochs"), m1.at("epochs")) << method;
    // DSC's golden-section search on alpha compares losses that differ by rounding near its optimum, so its
    // alpha agrees to the search's tolerance (5e-7 of a grid step), not to rounding: measured 1.4e-7 dB held out.
    const double bound = method == "dsc" ? 1e-5 : 1e-9;
    for (const char* k : {"psnr_db", "psnr_test_db"})
      EXPECT_NEAR(m2.at(k).get<double>(), m1.at(k).get<double>(), bound) << method << " " << k;
  }
}

/// The epoch count of `out`/checkpoint.pt (0: none yet); throws if it is not whole.
int64_t checkpoint_epoch(const fs::path& out) {
  if (!fs::exists(out / "checkpoint.pt")) return 0;
  torch::serialize::InputArchive archive;
  archive.load_from((out / "checkpoint.pt").string());
  torch::Tensor epoch;
  archive.read("epoch", epoch);
  return epoch.item<int64_t>();
}

/// Two ranks fitting into `out` with a checkpoint after every epoch, once it holds at least two epochs.
std::vector<Child> ranks_with_a_checkpoint(const fs::path& out, const fs::path& logs, double timeout_s) {
  auto ranks = spawn_ranks(2, free_port(),
                           fit_args(out, 100000, {"--checkpoint-epochs", "1", "--dist-timeout",
                                                  std::to_string(timeout_s)}),
                           logs);
  EXPECT_TRUE(den::test::wait_until([&] { return checkpoint_epoch(out) >= 2; }, 120)) << ranks[0].error_text();
  return ranks;
}

double seconds_until_exit(const Child& c, double limit, int* status) {
  const auto t0 = std::chrono::steady_clock::now();
  *status = den::test::wait_child(c, limit);
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// A one-process resume of `out` for two more epochs than its checkpoint holds: its metrics.
nlohmann::json resume_in_one_process(const fs::path& out, const fs::path& logs) {
  const int64_t at = checkpoint_epoch(out);  // whole, or this throws
  EXPECT_GE(at, 2);
  auto resumed = den::test::spawn_child(fit_args(out, at + 2, {"--resume"}), (logs / "resume.err").string());
  EXPECT_TRUE(exited_ok(den::test::wait_child(resumed, 300))) << resumed.error_text();
  auto m = read_json(out / "metrics.json");
  EXPECT_EQ(m.at("resumed_from").get<int64_t>(), at);
  EXPECT_EQ(m.at("epochs").get<int64_t>(), at + 2);
  EXPECT_EQ(m.at("world_size").get<int64_t>(), 1);
  return m;
}

TEST_F(DataParallel, KilledRankEndsTheRunAndTheCheckpointResumesInOneProcess) {
  den::test::TempDir dir("den_dp_kill");
  const auto out = dir.path / "out";
  auto ranks = ranks_with_a_checkpoint(out, dir.path, 30);
  ::kill(ranks[1].pid, SIGKILL);
  den::test::wait_child(ranks[1], 10);
  int status = 0;
  const double s = seconds_until_exit(ranks[0], 60, &status);
  ASSERT_NE(status, -1) << "rank 0 still runs 60 s after rank 1 died";
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) != 0);
  EXPECT_LT(s, 30.0) << "not within the timeout";  // a closed connection fails at once
  const auto err = ranks[0].error_text();
  EXPECT_NE(err.find("rank 0 of 2"), std::string::npos) << err;
  EXPECT_NE(err.find("another rank died or did not answer"), std::string::npos) << err;
  resume_in_one_process(out, dir.path);
}

TEST_F(DataParallel, HungRankEndsTheRunWithinTheTimeout) {
  den::test::TempDir dir("den_dp_hang");
  const auto out = dir.path / "out";
  const double timeout_s = 4;
  auto ranks = ranks_with_a_checkpoint(out, dir.path, timeout_s);
  ::kill(ranks[1].pid, SIGSTOP);  // alive, its connections open, answering nothing
  int status = 0;
  const double s = seconds_until_exit(ranks[0], 60, &status);
  ::kill(ranks[1].pid, SIGKILL);
  den::test::wait_child(ranks[1], 10);
  ASSERT_NE(status, -1) << "rank 0 still runs 60 s after rank 1 hung";
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) != 0);
  // The collective in flight fails after the timeout (rank 0 may be writing a checkpoint when rank 1 stops).
  EXPECT_LT(s, timeout_s + 10) << ranks[0].error_text();
  const auto err = ranks[0].error_text();
  EXPECT_NE(err.find("did not answer within 4 s"), std::string::npos) << err;
  resume_in_one_process(out, dir.path);
}

TEST_F(DataParallel, TorchrunStartsADataParallelFit) {
  if (!fs::exists("/usr/bin/torchrun")) GTEST_SKIP() << "torchrun is missing: apt install python3-torch";
  den::test::TempDir dir("den_dp_torchrun");
  const auto out = dir.path / "out";
  auto args = fit_args(out, 2);
  args.insert(args.begin(), {"/usr/bin/torchrun", "--nproc_per_node", "2", "--no_python", "-r", "1", "-t", "1",
                             "--master_port", std::to_string(free_port())});
  auto run = den::test::spawn_child(args, (dir.path / "torchrun.err").string());
  ASSERT_TRUE(exited_ok(den::test::wait_child(run, 300))) << run.error_text();
  const auto m = read_json(out / "metrics.json");
  EXPECT_EQ(m.at("world_size"), 2);
  EXPECT_EQ(m.at("epochs"), 2);
}
/// Two network namespaces joined by a veth link, each with its own network stack, addresses and routes: two
/// machines as far as the network goes (they share the file system, like nodes on a shared volume). Created
/// with ip(8); removed, with the link, when the object goes.
struct TwoHosts {
  std::string a, b, error;
  const std::string address_a = "10.77.0.1", address_b = "10.77.0.2";
  bool ready = false;
  static int sh(const std::string& command, std::string* output = nullptr) {
    std::string text;
    FILE* p = ::popen((command + " 2>&1").c_str(), "r");
    if (!p) return -1;
    char buf[256];
    while (std::fgets(buf, sizeof buf, p)) text += buf;
    if (output) *output = text;
    return ::pclose(p);
  }
  TwoHosts() {
    const std::string tag = std::to_string(::getpid());
    a = "den" + tag + "a";
    b = "den" + tag + "b";
    const std::vector<std::string> steps{
        "ip netns add " + a, "ip netns add " + b, "ip link add veth" + tag + "a type veth peer name veth" + tag + "b",
        "ip link set veth" + tag + "a netns " + a, "ip link set veth" + tag + "b netns " + b,
        "ip -n " + a + " addr add " + address_a + "/24 dev veth" + tag + "a",
        "ip -n " + b + " addr add " + address_b + "/24 dev veth" + tag + "b",
        "ip -n " + a + " link set veth" + tag + "a up", "ip -n " + b + " link set veth" + tag + "b up",
        "ip -n " + a + " link set lo up", "ip -n " + b + " link set lo up"};
    for (const auto& step : steps) {
      std::string out;
      if (sh(step, &out) != 0) {
        error = step + ": " + out;
        return;
      }
    }
    ready = true;
  }
  ~TwoHosts() {
    sh("ip netns del " + a);  // the link goes with its ends' namespaces
    sh("ip netns del " + b);
  }
  std::string interface_of(const std::string& ns) const { return "veth" + ns.substr(3); }
};

TEST_F(DataParallel, TwoHostsOfTheirOwnNetworkFitAsOneProcess) {
  if (!fs::exists("/usr/bin/torchrun")) GTEST_SKIP() << "torchrun is missing: apt install python3-torch";
  if (::geteuid() != 0 || !fs::exists("/usr/sbin/ip"))
    GTEST_SKIP() << "two network namespaces need root and ip(8) (iproute2)";
  TwoHosts hosts;
  if (!hosts.ready) GTEST_SKIP() << "this machine refuses network namespaces (" << hosts.error << ")";
  den::test::TempDir dir("den_dp_hosts");
  const auto one = dir.path / "one", two = dir.path / "two";
  auto single = den::test::spawn_child(fit_args(one, 3), (dir.path / "one.err").string());
  ASSERT_TRUE(exited_ok(den::test::wait_child(single, 300))) << single.error_text();
  // torchrun's multi-node form on each host: static rendezvous at host a's address, one rank per host, Gloo on
  // each host's own link (GLOO_SOCKET_IFNAME, as on real machines with several interfaces).
  std::vector<Child> nodes;
  for (int node = 0; node < 2; ++node) {
    const std::string& ns = node == 0 ? hosts.a : hosts.b;
    auto args = fit_args(two, 3);
    args.insert(args.begin(), {"/usr/sbin/ip", "netns", "exec", ns, "/usr/bin/torchrun", "--nnodes", "2",
                               "--node_rank", std::to_string(node), "--nproc_per_node", "1", "--master_addr",
                               hosts.address_a, "--master_port", "29500", "--no_python", "-r", "1", "-t", "1"});
    nodes.push_back(den::test::spawn_child(args, (dir.path / ("node" + std::to_string(node) + ".err")).string(),
                                           {"GLOO_SOCKET_IFNAME=" + hosts.interface_of(ns)}));
  }
  for (auto& n : nodes) ASSERT_TRUE(exited_ok(den::test::wait_child(n, 300))) << n.error_text();
  const auto m1 = read_json(one / "metrics.json"), m2 = read_json(two / "metrics.json");
  EXPECT_EQ(m2.at("world_size"), 2);
  EXPECT_EQ(m2.at("n_points"), m1.at("n_points"));
  // The same arithmetic as two ranks on loopback (DenFitOnTwoRanksWritesWhatOneProcessWrites' bounds).
  for (const char* k : {"psnr_db", "psnr_test_db", "psnr_init_db"})
    EXPECT_NEAR(m2.at(k).get<double>(), m1.at(k).get<double>(), 1e-9) << k;
  EXPECT_LT(max_rel(checkpoint_parameters(two), checkpoint_parameters(one)), 1e-12);
}
}  // namespace
#endif
