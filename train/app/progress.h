#pragma once
// Training progress on stderr: a one-line bar on a terminal (epoch, loss, PSNR, rate, ETA), plain log lines
// otherwise (CI, pipes, files).
#include <den/train/trainer.h>

#include <string>

namespace den {

class Progress {
 public:
  /// total_epochs: the run's target; terminal: draw a bar (default: stderr is a terminal).
  explicit Progress(int64_t total_epochs, int terminal = -1);
  void update(const EpochLog& log);
  /// End the bar's line.
  void finish();

 private:
  int64_t total_;
  bool terminal_;
  int64_t first_epoch_ = -1;
  double first_seconds_ = 0;
};

}  // namespace den
