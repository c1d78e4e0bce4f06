#pragma once
// Data-parallel fits join PyTorch's own distributed engine (c10d): a TCPStore for the rendezvous and a Gloo process
// group for the collectives, set up from torchrun's environment (MASTER_ADDR, MASTER_PORT, WORLD_SIZE, RANK,
// LOCAL_RANK; under torchrun's agent store every rank is a client of the store torchrun hosts). A default
// Communicator is one process: every collective is the identity, at no cost.
//
// All collectives are in place on CPU tensors, and give every rank the same bits (Gloo's ring reduces each chunk
// on one rank and copies the result to the others). A rank that dies or stops answering makes the collective throw
// den::CommunicationError on the others within the timeout (a closed connection at once).
#include <torch/torch.h>

#include <memory>
#include <stdexcept>
#include <string>

namespace den {

/// What torchrun (or any launcher that sets the same variables) tells a process; world_size 1 without it.
struct LaunchEnvironment {
  int rank = 0;
  int world_size = 1;
  int local_rank = 0;
  int local_world_size = 1;
  std::string master_addr;
  int master_port = 0;
  /// torchrun's own store serves the rendezvous (TORCHELASTIC_USE_AGENT_STORE=True): every rank is a client,
  /// under the prefix /worker/attempt_<TORCHELASTIC_RESTART_COUNT> as PyTorch's own workers use.
  bool agent_store = false;
  std::string restart_count = "0";

  bool distributed() const { return world_size > 1; }
  /// From the process environment; throws c10::Error naming the variable that is missing or malformed when
  /// WORLD_SIZE says more than one process.
  static LaunchEnvironment from_process();
};

struct CommunicatorOptions {
  CommunicatorOptions() = default;
  /// Seconds a collective (and the rendezvous) waits for the other ranks before it fails: the bound on how
  /// long a hung rank holds the others. Longer than the slowest step between two collectives (a checkpoint
  /// written by rank 0, a capture loaded by the slowest rank).
  TORCH_ARG(double, timeout_seconds) = 120.0;
  /// The address the ranks' Gloo connections use ("" : MASTER_ADDR's own interface for loopback rendezvous,
  /// else this host's name).
  TORCH_ARG(std::string, hostname) = "";
};

/// A collective failed: another rank died, hung past the timeout, or the rendezvous could not complete.
class CommunicationError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class Communicator {
 public:
  /// One process (rank 0 of 1).
  Communicator() = default;
  /// Join the process group `env` describes (world_size 1: one process, nothing is joined).
  static Communicator join(const LaunchEnvironment& env, const CommunicatorOptions& options = {});
  /// join(LaunchEnvironment::from_process(), options).
  static Communicator from_process(const CommunicatorOptions& options = {});

  int rank() const { return rank_; }
  int world_size() const { return world_size_; }
  bool is_root() const { return rank_ == 0; }
  bool distributed() const { return world_size_ > 1; }
  double timeout_seconds() const { return timeout_seconds_; }

  /// Element-wise sum (`sum`) or maximum (`max`) over the ranks, in place; `t`: a contiguous CPU tensor of the
  /// same shape and dtype on every rank.
  void sum(torch::Tensor& t) const;
  void max(torch::Tensor& t) const;
  /// One value summed or maximised over the ranks (one process: `x`).
  double sum(double x) const;
  double max(double x) const;
  /// Rank `root`'s values to every rank, in place.
  void broadcast(torch::Tensor& t, int root = 0) const;
  /// Every rank's `local` [k_r, ...] (k_r may differ, the rest of the shape not) concatenated in rank order.
  torch::Tensor all_gather_rows(const torch::Tensor& local) const;
  void barrier() const;
  /// Throws c10::Error saying which ranks disagree when `value` (e.g. a hash of what each rank loaded) is not
  /// the same on all ranks; `what` names it.
  void check_same(int64_t value, const std::string& what) const;

 private:
  struct Group;
  std::shared_ptr<Group> group_;
  int rank_ = 0, world_size_ = 1;
  double timeout_seconds_ = CommunicatorOptions().timeout_seconds();
};

}  // namespace den
