#include <den/util/interrupt.h>

#include <atomic>
#include <csignal>

namespace den {
namespace {

std::atomic<int> requested{0};
static_assert(std::atomic<int>::is_always_lock_free, "the signal handler needs a lock-free flag");

extern "C" void on_stop_signal(int signal) {
  requested.store(signal, std::memory_order_relaxed);
  std::signal(signal, SIG_DFL);  // a second Ctrl-C ends the process at once
}

}  // namespace

void install_stop_handlers() {
  struct sigaction action {};
  action.sa_handler = on_stop_signal;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART;  // reads and writes in flight carry on; the loops poll the flag
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

bool stop_requested() { return requested.load(std::memory_order_relaxed) != 0; }

int stop_signal() { return requested.load(std::memory_order_relaxed); }

std::string stop_reason_name() {
  switch (stop_signal()) {
    case 0: return "";
    case SIGINT: return "SIGINT";
    case SIGTERM: return "SIGTERM";
    case -1: return "a stop request";
    default: return "signal " + std::to_string(stop_signal());
  }
}

void request_stop(int signal) { requested.store(signal == 0 ? -1 : signal, std::memory_order_relaxed); }

}  // namespace den
