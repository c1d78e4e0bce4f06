// Long runs survive what happens to long runs: SIGKILL at 20 seeded random moments of one run, each followed by
// a resume, ends in the uninterrupted run's tables bit for bit with every checkpoint whole on the way; SIGINT
// and SIGTERM stop a fit cleanly with a checkpoint that resumes exactly; a second fit on the same folder refuses
// at once; a full disk while writing a checkpoint or an output leaves the previous files whole and says so.
#include "checkpoint_support.h"
#include "process_support.h"
#include "test_support.h"

#include <den/io/folder_lock.h>
#include <den/train/app/run.h>
#include <den/train/checkpoint.h>
#include <den/util/blas.h>

#include <sys/mount.h>
#include <sys/resource.h>

#include <csignal>
#include <map>
#include <memory>
#include <random>

namespace {
namespace fs = std::filesystem;
using den::test::Child;
using den::test::expect_identical;
const auto& model_tensors = den::test::checkpoint_tensors;
const auto& bytes = den::test::file_bytes;

const int64_t kKillEpochs = 400;  // several times what 20 kills take, even on a busy machine: the run outlasts them
const int64_t kEpochs = 300;       // the signal and lock tests' runs

den::RunOptions options(const fs::path& out, int64_t epochs = kEpochs) {
  return den::RunOptions().out(out.string()).n_c(3).progress(false).trainer(
      den::TrainerOptions().epochs(epochs).seconds(0).batch_size(256).seed(5));  // no budget: no clock in the result
}

#ifdef DEN_CLI_PATH
/// The same fit as options() through the den program, resuming whatever checkpoint `out` holds.
Child spawn_fit(const fs::path& out, const std::string& stderr_path, int64_t epochs = kEpochs) {
  return den::test::spawn_child({DEN_CLI_PATH, "--threads", "2", "fit", "--out", out.string(), "--nc", "3",
                                 "--epochs", std::to_string(epochs), "--seconds", "0", "--batch-size", "256", "--seed", "5",
                                 "--no-progress", "--resume"},
                                stderr_path);
}
#endif

/// The epoch count a checkpoint holds, and whether it holds an epoch stopped part-way; throws if not whole.
std::pair<int64_t, bool> checkpoint_position(const fs::path& path) {
  torch::serialize::InputArchive archive;
  archive.load_from(path.string());
  torch::Tensor epoch, order;
  archive.read("epoch", epoch);
  return {epoch.item<int64_t>(), archive.try_read("cursor_order", order)};
}

/// The uninterrupted run of `epochs` epochs (in this process, at the den program's thread count), once per
/// test process.
struct Reference {
  den::test::TempDir dir{"den_crash_reference"};
  nlohmann::json metrics;
  std::vector<torch::Tensor> tensors;
};
const Reference& reference(int64_t epochs) {
  static std::map<int64_t, std::unique_ptr<Reference>> runs;
  auto& r = runs[epochs];
  if (!r) {
    r = std::make_unique<Reference>();
    r->metrics = den::run_fit(options(r->dir.path / "out", epochs));
    r->tensors = model_tensors(r->dir.path / "out");
  }
  return *r;
}

class CrashSafety : public ::testing::Test {
 protected:
  void SetUp() override {
    at::set_num_threads(2);  // the thread count of the den program below: the same arithmetic
    den::limit_blas_threads();
  }
};

TEST_F(CrashSafety, TwentySigkillsThenResumeEqualUninterrupted) {
#ifndef DEN_CLI_PATH
  GTEST_SKIP() << "built without the den program (DEN_BUILD_CLI=OFF): nothing to kill";
#else
  den::test::TempDir dir("den_kills");
  const auto out = dir.path / "out";
  std::mt19937 rng(2026);
  // Kill 0 comes right after the first checkpoint, which also measures the program's start (LibTorch, the
  // capture, the k-means start: longer on a busy machine). Then, alternately, a kill at a
  // seeded moment of the start (before the process's first checkpoint) and one at a seeded moment of training
  // (0 to 0.3 s after the process's checkpoint first advances: before, during or after a checkpoint's write).
  double start_s = 0;
  int64_t last_epoch = 0, advanced = 0;
  auto epoch_now = [&] {
    try {
      return fs::exists(out / "checkpoint.pt") ? checkpoint_position(out / "checkpoint.pt").first : int64_t{0};
    } catch (const c10::Error&) {
      return int64_t{-1};  // being replaced this instant
    }
  };
  for (int k = 0; k < 20; ++k) {
    auto child = spawn_fit(out, dir.file("stderr.txt"), kKillEpochs);
    ASSERT_GT(child.pid, 0);
    const auto spawned = std::chrono::steady_clock::now();
    auto since_spawn = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - spawned).count(); };
    double at = 0;
    if (k == 0) {
      ASSERT_TRUE(den::test::wait_until([&] { return fs::exists(out / "checkpoint.pt"); }, 120)) << child.error_text();
      start_s = since_spawn();
    } else if (k % 2 == 1) {
      std::this_thread::sleep_for(std::chrono::duration<double>(std::uniform_real_distribution<double>(0.05, start_s)(rng)));
    } else {
      ASSERT_TRUE(den::test::wait_until([&] { return epoch_now() > last_epoch; }, 120)) << child.error_text();
      std::this_thread::sleep_for(std::chrono::duration<double>(std::uniform_real_distribution<double>(0, 0.3)(rng)));
    }
    at = since_spawn();
    ::kill(child.pid, SIGKILL);
    const int status = den::test::wait_child(child, 30);
    ASSERT_TRUE(status != -1 && WIFSIGNALED(status))
        << "kill " << k << " at " << at << " s: the run ended before it (raise kKillEpochs): " << child.error_text();
    if (!fs::exists(out / "checkpoint.pt")) continue;  // killed before its first checkpoint
    std::pair<int64_t, bool> position;
    ASSERT_NO_THROW(position = checkpoint_position(out / "checkpoint.pt")) << "kill " << k << ": not whole";
    ASSERT_NO_THROW(model_tensors(out)) << "kill " << k << ": the checkpoint's model is not whole";
    EXPECT_GE(position.first, last_epoch) << "kill " << k << ": the checkpoint went back";
    advanced += position.first > last_epoch;
    last_epoch = position.first;
  }
  std::cout << "[ kills ] 20 kills (the program starts in " << start_s << " s), the checkpoint advanced after "
            << advanced << ", at epoch " << last_epoch << " of " << kKillEpochs << std::endl;
  EXPECT_GE(advanced, 10) << "too few kills landed in training for the test to mean anything";
  EXPECT_LT(last_epoch, kKillEpochs);
  auto resumed = den::run_fit(options(out, kKillEpochs).resume(true));
  const auto& ref = reference(kKillEpochs);
  EXPECT_EQ(resumed["resumed_from"].get<int64_t>(), last_epoch);
  expect_identical(ref.tensors, model_tensors(out));
  EXPECT_EQ(resumed["psnr_db"].get<double>(), ref.metrics["psnr_db"].get<double>());
  EXPECT_EQ(resumed["psnr_test_db"].get<double>(), ref.metrics["psnr_test_db"].get<double>());
#endif
}

/// Stop a running fit with `signal` once it has trained a few epochs; it must exit with 128 + signal within a
/// few seconds, say why, and leave a checkpoint; returns whether that checkpoint holds an epoch part-way.
bool stop_with(int signal, const fs::path& out, den::test::TempDir& dir) {
#ifdef DEN_CLI_PATH
  auto child = spawn_fit(out, dir.file("stderr.txt"));
  EXPECT_GT(child.pid, 0);
  const bool training = den::test::wait_until(
      [&] {
        try {
          return fs::exists(out / "checkpoint.pt") && checkpoint_position(out / "checkpoint.pt").first >= 3;
        } catch (const c10::Error&) {
          return false;  // being replaced this instant: the rename is atomic, the read may race it
        }
      },
      60);
  EXPECT_TRUE(training) << child.error_text();
  std::this_thread::sleep_for(std::chrono::milliseconds(37));  // somewhere inside an epoch
  ::kill(child.pid, signal);
  const auto sent = std::chrono::steady_clock::now();
  const int status = den::test::wait_child(child, 20);
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - sent).count();
  EXPECT_NE(status, -1) << "still running 20 s after the signal";
  if (status == -1) ::kill(child.pid, SIGKILL), den::test::wait_child(child, 10);
  EXPECT_TRUE(WIFEXITED(status)) << "ended by the signal itself, not cleanly";
  EXPECT_EQ(WEXITSTATUS(status), 128 + signal);
  const std::string text = child.error_text();
  EXPECT_NE(text.find(std::string("stopped by ") + (signal == SIGINT ? "SIGINT" : "SIGTERM")), std::string::npos)
      << text;
  EXPECT_NE(text.find("--resume"), std::string::npos) << text;
  EXPECT_FALSE(fs::exists(out / "metrics.json")) << "a stopped fit wrote the outputs of an unfinished run";
  const auto position = checkpoint_position(out / "checkpoint.pt");
  std::cout << "[ " << (signal == SIGINT ? "SIGINT" : "SIGTERM") << " ] stopped in " << took << " s at epoch "
            << position.first << (position.second ? ", part-way through the next" : ", at its end") << std::endl;
  EXPECT_LT(position.first, kEpochs);
  return position.second;
#else
  return false;
#endif
}

TEST_F(CrashSafety, SigintAndSigtermStopCleanlyAndResumeExactly) {
#ifndef DEN_CLI_PATH
  GTEST_SKIP() << "built without the den program (DEN_BUILD_CLI=OFF): nothing to signal";
#else
  for (int signal : {SIGINT, SIGTERM}) {
    den::test::TempDir dir("den_signal");
    const auto out = dir.path / "out";
    stop_with(signal, out, dir);
    auto resumed = den::run_fit(options(out).resume(true));
    EXPECT_GT(resumed["resumed_from"].get<int64_t>(), 0);
    expect_identical(reference(kEpochs).tensors, model_tensors(out));
    EXPECT_EQ(resumed["psnr_db"].get<double>(), reference(kEpochs).metrics["psnr_db"].get<double>());
  }
#endif
}

TEST_F(CrashSafety, SecondFitOnTheSameFolderRefusesAndTheFirstGoesOn) {
#ifndef DEN_CLI_PATH
  GTEST_SKIP() << "built without the den program (DEN_BUILD_CLI=OFF): no second process";
#else
  den::test::TempDir dir("den_lock");
  const auto out = dir.path / "out";
  auto first = spawn_fit(out, dir.file("stderr.txt"));
  ASSERT_GT(first.pid, 0);
  ASSERT_TRUE(den::test::wait_until([&] { return fs::exists(out / "checkpoint.pt"); }, 60)) << first.error_text();
  try {
    den::run_fit(options(out));
    FAIL() << "a second fit on a folder in use was accepted";
  } catch (const c10::Error& e) {
    const std::string msg = e.what_without_backtrace();
    EXPECT_NE(msg.find("in use by another den process (pid " + std::to_string(first.pid)), std::string::npos)
        << msg;
    EXPECT_NE(msg.find(out.string()), std::string::npos) << msg;
  }
  EXPECT_EQ(den::test::wait_child(first, 0.2), -1) << "the first fit did not go on: " << first.error_text();
  // The lock dies with its process, however it dies: after SIGKILL the folder is free, and the checkpoint the
  // first fit wrote resumes.
  ::kill(first.pid, SIGKILL);
  den::test::wait_child(first, 30);
  auto resumed = den::run_fit(options(out).resume(true));
  expect_identical(reference(kEpochs).tensors, model_tensors(out));
  // One process may claim a folder it holds already (the n_c sweep's runs inside the sweep): claims nest.
  auto outer = den::FolderLock::acquire(out.string(), "test");
  EXPECT_NO_THROW(den::FolderLock::acquire(out.string(), "test"));
#endif
}

/// A tmpfs of `bytes` at `dir` for the scope (needs root), so that a write can fail with ENOSPC.
struct SmallDisk {
  fs::path dir;
  bool mounted = false;
  SmallDisk(const fs::path& d, int64_t bytes) : dir(d) {
    fs::create_directories(dir);
    const std::string size = "size=" + std::to_string(bytes);
    mounted = ::geteuid() == 0 && ::mount("tmpfs", dir.c_str(), "tmpfs", 0, size.c_str()) == 0;
  }
  ~SmallDisk() {
    if (mounted) ::umount2(dir.c_str(), MNT_DETACH);
  }
  /// Fill it to the last byte; the filler file's path.
  fs::path fill() const {
    const auto filler = dir / "filler";
    std::ofstream f(filler, std::ios::binary);
    std::vector<char> block(4096, 'x');
    while (f.write(block.data(), static_cast<std::streamsize>(block.size()))) {
    }
    f.close();
    std::ofstream g(filler, std::ios::binary | std::ios::app);  // the last partial block
    while (g.put('x')) g.flush();
    return filler;
  }
};

/// Every file in `out` by name with its bytes (not the folder's lock, which holds the last owner's id).
std::map<std::string, std::string> files_of(const fs::path& out) {
  std::map<std::string, std::string> all;
  for (const auto& e : fs::recursive_directory_iterator(out))
    if (e.is_regular_file() && e.path().filename() != ".den.lock")
      all[fs::relative(e.path(), out).string()] = bytes(e.path());
  return all;
}

TEST_F(CrashSafety, FullDiskKeepsThePreviousFilesAndSaysSo) {
  den::test::TempDir dir("den_full");
  SmallDisk disk(dir.path / "disk", 24 << 20);
  if (!disk.mounted) GTEST_SKIP() << "needs root to mount a small tmpfs (mount(2) with CAP_SYS_ADMIN)";
  const auto out = disk.dir / "out";
  // A finished DEN fit, then its resume for more epochs on a full disk: the first checkpoint write fails.
  den::run_fit(options(out, 3));
  const auto before = files_of(out);
  ASSERT_TRUE(before.count("checkpoint.pt") && before.count("metrics.json"));
  const auto filler = disk.fill();
  try {
    den::run_fit(options(out, 6).resume(true));
    FAIL() << "a checkpoint was written to a full disk";
  } catch (const c10::Error& e) {
    const std::string msg = e.what_without_backtrace();
    std::cout << "[ full disk ] " << msg.substr(0, msg.find('\n')) << std::endl;
    EXPECT_NE(msg.find("No space left on device"), std::string::npos) << msg;
    EXPECT_NE(msg.find("the previous " + (out / "checkpoint.pt").string() + " is left as it was"),
              std::string::npos) << msg;
  }
  EXPECT_EQ(files_of(out), before) << "a failed write changed or left behind a file";

  // A baseline (no checkpoint) on a disk with a little room: some outputs are replaced, the rest fail; every
  // file is the previous one or a whole new one, no temporary is left, and the error says so.
  fs::remove(filler);
  const auto io_out = disk.dir / "io";
  den::run_fit(options(io_out, 2).method(den::Method::Io));
  const auto io_before = files_of(io_out);
  disk.fill();
  fs::resize_file(disk.dir / "filler", fs::file_size(disk.dir / "filler") - 16384);
  try {
    den::run_fit(options(io_out, 3).method(den::Method::Io).trainer(den::TrainerOptions().epochs(3).seed(6)));
    FAIL() << "every output fitted on an almost full disk";
  } catch (const c10::Error& e) {
    const std::string msg = e.what_without_backtrace();
    EXPECT_NE(msg.find("Every file there is whole"), std::string::npos) << msg;
  }
  const auto io_after = files_of(io_out);
  EXPECT_EQ(io_after.size(), io_before.size()) << "a temporary was left behind, or a file lost";
  int replaced = 0;
  for (const auto& [name, content] : io_after) {
    ASSERT_TRUE(io_before.count(name)) << name << " is new: a temporary left behind?";
    if (content == io_before.at(name)) continue;
    ++replaced;
    if (name.size() > 5 && name.substr(name.size() - 5) == ".json")
      EXPECT_NO_THROW(nlohmann::json::parse(content)) << name << " was replaced by a partial file";
  }
  std::cout << "[ full disk ] " << replaced << " of " << io_after.size() << " outputs replaced before the disk "
            << "filled" << std::endl;
}

TEST_F(CrashSafety, FailedCheckpointWriteInAnotherProcessKeepsThePreviousOne) {
#ifndef DEN_CLI_PATH
  GTEST_SKIP() << "built without the den program (DEN_BUILD_CLI=OFF)";
#else
  // Without root, the same fault as a full disk: the program runs under a file-size limit below a checkpoint's
  // size, so its checkpoint write fails part-way (EFBIG; SIGXFSZ ignored, as the shell's `ulimit -f` with a
  // trap would). It must exit with an error naming the file and keep the previous checkpoint byte for byte.
  den::test::TempDir dir("den_fsize");
  const auto out = dir.path / "out";
  den::run_fit(options(out, 3));
  const auto before = files_of(out);
  const auto checkpoint_size = static_cast<rlim_t>(before.at("checkpoint.pt").size());
  struct rlimit saved {};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &saved), 0);
  auto old_handler = std::signal(SIGXFSZ, SIG_IGN);  // inherited across exec
  struct rlimit small = saved;
  small.rlim_cur = checkpoint_size / 2;
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &small), 0);
  auto child = spawn_fit(out, (fs::temp_directory_path() / ("den_fsize_" + std::to_string(::getpid()))).string(), 6);
  ::setrlimit(RLIMIT_FSIZE, &saved);  // the limit was the child's alone: this process writes nothing meanwhile
  std::signal(SIGXFSZ, old_handler);
  ASSERT_GT(child.pid, 0);
  const int status = den::test::wait_child(child, 120);
  const std::string text = child.error_text();
  fs::remove(child.stderr_path);
  ASSERT_NE(status, -1);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 1) << text;
  EXPECT_NE(text.find("File too large"), std::string::npos) << text;
  EXPECT_NE(text.find("the previous " + (out / "checkpoint.pt").string() + " is left as it was"), std::string::npos)
      << text;
  EXPECT_EQ(files_of(out), before) << "the failed write changed or left behind a file";
#endif
}

}  // namespace
