#include <den/train/app/progress.h>

#include <unistd.h>

#include <cstdio>

namespace den {

Progress::Progress(int64_t total_epochs, int terminal)
    : total_(total_epochs), terminal_(terminal < 0 ? ::isatty(STDERR_FILENO) != 0 : terminal != 0) {}

void Progress::update(const EpochLog& log) {
  if (first_epoch_ < 0) {
    // Rate and ETA count from the first epoch this process ran (a resumed run starts late).
    first_epoch_ = log.epoch - 1;
    first_seconds_ = log.seconds;
  }
  const double done = static_cast<double>(log.epoch - first_epoch_);
  const double rate = log.seconds > first_seconds_ ? (done - 1) / (log.seconds - first_seconds_) : 0.0;
  const double eta = rate > 0 ? static_cast<double>(total_ - log.epoch) / rate : 0.0;
  if (terminal_) {
    const int width = 24;
    const int filled = total_ > 0 ? static_cast<int>(width * log.epoch / total_) : width;
    std::string bar(static_cast<size_t>(filled), '#');
    bar.resize(width, ' ');
    std::fprintf(stderr, "\r epoch %lld/%lld [%s] loss %.3e  psnr %6.2f dB  %.2f ep/s  ETA %4.0fs ",
                 static_cast<long long>(log.epoch), static_cast<long long>(total_), bar.c_str(), log.loss,
                 log.psnr_db, rate, eta);
  } else {
    std::fprintf(stderr, "epoch %lld/%lld loss %.6e psnr %.3f dB time %.2f s\n", static_cast<long long>(log.epoch),
                 static_cast<long long>(total_), log.loss, log.psnr_db, log.seconds);
  }
  std::fflush(stderr);
}

void Progress::finish() {
  if (terminal_) std::fprintf(stderr, "\n");
}

}  // namespace den
