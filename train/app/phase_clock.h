#pragma once
// The wall time of a run's phases, for metrics.json's "timings" (train/app/run.h).
#include <nlohmann/json.hpp>

#include <chrono>
#include <string>

namespace den {

/// Marks phases into `timings` ("<phase>_s": seconds, in the order they ran).
class PhaseClock {
 public:
  explicit PhaseClock(nlohmann::json& timings) : timings_(timings) {}
  /// The time since the last mark (or construction) is `phase`'s.
  void mark(const std::string& phase) {
    const auto now = std::chrono::steady_clock::now();
    timings_[phase + "_s"] = std::chrono::duration<double>(now - last_).count();
    last_ = now;
  }
  /// Seconds since construction.
  double total() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

 private:
  nlohmann::json& timings_;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now(), last_ = start_;
};

}  // namespace den
