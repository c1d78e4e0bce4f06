#include <den/train/distributed/communicator.h>

// Debian's libtorch is built with Gloo (USE_C10D_GLOO); its header declares the group only under the macro.
#ifndef USE_C10D_GLOO
#define USE_C10D_GLOO 1
#endif
#include <torch/csrc/distributed/c10d/PrefixStore.hpp>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include <chrono>
#include <cstdlib>
#include <sstream>

namespace den {
namespace {
std::string env_text(const char* name) {
  const char* v = std::getenv(name);
  return v ? std::string(v) : std::string();
}

/// The integer in `name`, or `fallback` when it is unset; malformed or out of [low, high]: an error naming it.
int env_int(const char* name, int fallback, int low, int high) {
  const std::string text = env_text(name);
  if (text.empty()) return fallback;
  size_t used = 0;
  long value = 0;
  try {
    value = std::stol(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  TORCH_CHECK(used == text.size() && value >= low && value <= high, "den: the environment variable ", name, " is '",
              text, "'; expected an integer in [", low, ", ", high, "] (as torchrun sets it)");
  return static_cast<int>(value);
}

std::chrono::milliseconds to_ms(double seconds) {
  return std::chrono::milliseconds(static_cast<int64_t>(seconds * 1000.0));
}
}  // namespace

LaunchEnvironment LaunchEnvironment::from_process() {
  LaunchEnvironment e;
  e.world_size = env_int("WORLD_SIZE", 1, 1, 1 << 20);
  if (!e.distributed()) return e;
  for (const char* name : {"RANK", "MASTER_ADDR", "MASTER_PORT"})
    TORCH_CHECK(!env_text(name).empty(), "den: WORLD_SIZE is ", e.world_size, " but ", name,
                " is not set: start the ranks with torchrun, or set MASTER_ADDR, MASTER_PORT, WORLD_SIZE and RANK "
                "(LOCAL_RANK, LOCAL_WORLD_SIZE optional) as it does");
  e.rank = env_int("RANK", 0, 0, e.world_size - 1);
  e.local_rank = env_int("LOCAL_RANK", 0, 0, e.world_size - 1);
  e.local_world_size = env_int("LOCAL_WORLD_SIZE", 1, 1, e.world_size);
  e.master_addr = env_text("MASTER_ADDR");
  e.master_port = env_int("MASTER_PORT", 0, 1, 65535);
  e.agent_store = env_text("TORCHELASTIC_USE_AGENT_STORE") == "True";
  if (!env_text("TORCHELASTIC_RESTART_COUNT").empty()) e.restart_count = env_text("TORCHELASTIC_RESTART_COUNT");
  return e;
}

struct Communicator::Group {
  c10::intrusive_ptr<c10d::Store> store;
  c10::intrusive_ptr<c10d::ProcessGroupGloo> pg;
};

Communicator Communicator::from_process(const CommunicatorOptions& options) {
  return join(LaunchEnvironment::from_process(), options);
}

Communicator Communicator::join(const LaunchEnvironment& env, const CommunicatorOptions& options) {
  TORCH_CHECK(options.timeout_seconds() > 0, "den: the process group's timeout must be > 0 s, got ",
              options.timeout_seconds());
  Communicator c;
  c.timeout_seconds_ = options.timeout_seconds();
  if (!env.distributed()) return c;
  c.rank_ = env.rank;
  c.world_size_ = env.world_size;
  auto group = std::make_shared<Group>();
  std::ostringstream where;
  where << "rank " << env.rank << " of " << env.world_size << " (store " << env.master_addr << ":" << env.master_port
        << ")";
  try {
    c10d::TCPStoreOptions so;
    so.port = static_cast<uint16_t>(env.master_port);
    // PyTorch's own rule (torch/distributed/rendezvous.py): torchrun's agent hosts the store, or rank 0 does.
    so.isServer = !env.agent_store && env.rank == 0;
    so.numWorkers = env.agent_store ? c10::nullopt : c10::optional<size_t>(env.world_size);
    so.waitWorkers = false;
    so.timeout = to_ms(options.timeout_seconds());
    so.multiTenant = true;
    c10::intrusive_ptr<c10d::Store> tcp = c10::make_intrusive<c10d::TCPStore>(env.master_addr, so);
    const std::string prefix = env.agent_store ? "/worker/attempt_" + env.restart_count + "/den" : "den";
    group->store = c10::make_intrusive<c10d::PrefixStore>(prefix, tcp);
    auto go = c10d::ProcessGroupGloo::Options::create(to_ms(options.timeout_seconds()));
    const std::string ifname = env_text("GLOO_SOCKET_IFNAME");
    if (!options.hostname().empty())
      go->devices.push_back(c10d::ProcessGroupGloo::createDeviceForHostname(options.hostname()));
    else if (!ifname.empty())
      go->devices.push_back(c10d::ProcessGroupGloo::createDeviceForInterface(ifname));
    else
      go->devices.push_back(c10d::ProcessGroupGloo::createDefaultDevice());
    go->threads = 1;  // the collectives are small and sequential; the cores are the fit's
    group->pg = c10::make_intrusive<c10d::ProcessGroupGloo>(group->store, env.rank, env.world_size, go);
  } catch (const std::exception& e) {
    throw CommunicationError("den: " + where.str() + ": joining the process group failed within " +
                             std::to_string(options.timeout_seconds()) + " s: " + e.what());
  }
  c.group_ = std::move(group);
  return c;
}

namespace {
void check_tensor(const torch::Tensor& t, const char* op) {
  TORCH_CHECK(t.defined() && t.device().is_cpu() && t.is_contiguous(), "Communicator::", op,
              ": expected a defined, contiguous CPU tensor, got ", t.defined() ? t.toString() : "undefined");
}
}  // namespace

#define DEN_COLLECTIVE(NAME, CALL)                                                                              \
  do {                                                                                                          \
    try {                                                                                                       \
      auto work = (CALL);                                                                                       \
      work->wait(to_ms(timeout_seconds_));                                                                      \
    } catch (const std::exception& e) {                                                                         \
      std::ostringstream m;                                                                                     \
      m << "den: rank " << rank_ << " of " << world_size_ << ": " << NAME                                       \
        << " failed: another rank died or did not answer within " << timeout_seconds_                            \
        << " s (den fit --dist-timeout): " << e.what();                                                         \
      throw CommunicationError(m.str());                                                                        \
    }                                                                                                           \
  } while (0)

void Communicator::sum(torch::Tensor& t) const {
  if (!distributed()) return;
  check_tensor(t, "sum");
  std::vector<torch::Tensor> v{t};
  DEN_COLLECTIVE("an all-reduce (sum)", group_->pg->allreduce(v, c10d::AllreduceOptions{c10d::ReduceOp::SUM}));
}

void Communicator::max(torch::Tensor& t) const {
  if (!distributed()) return;
  check_tensor(t, "max");
  std::vector<torch::Tensor> v{t};
  c10d::AllreduceOptions o;
  o.reduceOp = c10d::ReduceOp::MAX;
  DEN_COLLECTIVE("an all-reduce (max)", group_->pg->allreduce(v, o));
}

double Communicator::sum(double x) const {
  if (!distributed()) return x;
  auto t = torch::tensor({x}, torch::kFloat64);
  sum(t);
  return t.item<double>();
}

double Communicator::max(double x) const {
  if (!distributed()) return x;
  auto t = torch::tensor({x}, torch::kFloat64);
  max(t);
  return t.item<double>();
}

void Communicator::broadcast(torch::Tensor& t, int root) const {
  if (!distributed()) return;
  check_tensor(t, "broadcast");
  std::vector<torch::Tensor> v{t};
  c10d::BroadcastOptions o;
  o.rootRank = root;
  DEN_COLLECTIVE("a broadcast", group_->pg->broadcast(v, o));
}

void Communicator::barrier() const {
  if (!distributed()) return;
  DEN_COLLECTIVE("a barrier", group_->pg->barrier());
}

torch::Tensor Communicator::all_gather_rows(const torch::Tensor& local_in) const {
  if (!distributed()) return local_in;
  auto local = local_in.contiguous();
  TORCH_CHECK(local.dim() >= 1 && local.scalar_type() != torch::kBool, "Communicator::all_gather_rows: expected a ",
              "numeric tensor with a row dimension, got ", local.sizes(), " ", local.scalar_type());
  auto counts = torch::zeros({world_size_}, torch::kInt64);
  counts[rank_] = local.size(0);
  sum(counts);
  const int64_t offset = counts.narrow(0, 0, rank_).sum().item<int64_t>();
  auto shape = local.sizes().vec();
  shape[0] = counts.sum().item<int64_t>();
  // Each rank's rows in place and zeros elsewhere, summed: x + 0 is x exactly, so every value arrives unchanged.
  auto all = torch::zeros(shape, local.options());
  all.narrow(0, offset, local.size(0)).copy_(local);
  sum(all);
  return all;
}

void Communicator::check_same(int64_t value, const std::string& what) const {
  if (!distributed()) return;
  auto all = all_gather_rows(torch::full({1}, value, torch::kInt64));
  auto a = all.accessor<int64_t, 1>();
  std::ostringstream differ;
  for (int r = 1; r < world_size_; ++r)
    if (a[r] != a[0]) differ << (differ.tellp() > 0 ? ", " : "") << r;
  TORCH_CHECK(differ.str().empty(), "den: the ranks disagree on ", what, ": ranks ", differ.str(),
              " differ from rank 0 (every rank must load the same capture with the same options)");
}

}  // namespace den
