#pragma once
// A request to stop a long computation early, from SIGINT or SIGTERM (den fit's Ctrl-C, a scheduler's kill) or
// from the caller's own code. The loops that run for long poll stop_requested(): DEN's trainer stops after the
// batch it is on and writes a checkpoint that resumes exactly (train/trainer.h), the baselines stop after their
// current step as at the end of a time budget. Nothing else in den installs signal handlers.
#include <stdexcept>
#include <string>

namespace den {

/// Install handlers for SIGINT and SIGTERM that record the signal (async-signal-safe: one atomic store) and
/// restore the default action, so that a second signal ends the process at once. Idempotent.
void install_stop_handlers();

/// Whether a stop was requested (by a handled signal or request_stop).
bool stop_requested();

/// The signal that requested the stop (SIGINT, SIGTERM), -1 for request_stop without a signal, 0 if none.
int stop_signal();

/// "SIGINT", "SIGTERM", "a stop request" for messages and metrics.json ("" if none).
std::string stop_reason_name();

/// Ask running loops to stop, as a signal would (signal: what stop_signal() reports; -1 = none).
void request_stop(int signal = -1);

/// Thrown by a fit stopped at a request after it saved what resumes it; what() says what was kept.
class Interrupted : public std::runtime_error {
 public:
  Interrupted(const std::string& message, int signal) : std::runtime_error(message), signal_(signal) {}
  /// The signal that stopped it (-1: request_stop).
  int signal() const { return signal_; }

 private:
  int signal_;
};

}  // namespace den
