// Checkpoints: N epochs, stop, resume, N more gives the same tensors as 2N epochs uninterrupted, also after the
// process was killed with SIGKILL mid-run; resuming with other options is refused with what differs; a checkpoint
// write that fails leaves the previous checkpoint intact.
#include <gtest/gtest.h>

#include <den/util/blas.h>

#include <den/train/checkpoint.h>
#include <den/train/app/run.h>

#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <thread>

extern char** environ;

namespace {
namespace fs = std::filesystem;

fs::path scratch(const std::string& name) {
  auto p = fs::temp_directory_path() / ("den_resume_" + std::to_string(::getpid()) + "_" + name);
  fs::remove_all(p);
  return p;
}

den::RunOptions options(const fs::path& out, int64_t epochs, double light_holdout = 0.0,
                        double lr_decay = den::TrainerOptions().lr_decay()) {
  return den::RunOptions().out(out.string()).n_c(3).progress(false).trainer(
      den::TrainerOptions().epochs(epochs).batch_size(256).seed(5).light_holdout(light_holdout).lr_decay(lr_decay));
}

/// The model tensors of a finished run's checkpoint.
std::vector<torch::Tensor> model_tensors(const fs::path& out) {
  auto model = den::Den(den::DenOptions(3, 3));
  den::load_model_state((out / "checkpoint.pt").string(), model);
  std::vector<torch::Tensor> t;
  for (const auto& p : model->named_parameters()) t.push_back(p.value().clone());
  for (const auto& b : model->named_buffers()) t.push_back(b.value().clone());
  return t;
}

std::string file_bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void expect_identical(const std::vector<torch::Tensor>& a, const std::vector<torch::Tensor>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t k = 0; k < a.size(); ++k) EXPECT_TRUE(torch::equal(a[k], b[k])) << "tensor " << k << " differs";
}

class Resume : public ::testing::Test {
 protected:
  void SetUp() override {
    at::set_num_threads(2);    // the same thread count in every run compared,
    den::limit_blas_threads();  // and the same BLAS threads as the den program the kill test spawns
  }
};

TEST_F(Resume, StopAndResumeEqualsUninterrupted) {
  // The resumed part raises the epoch count from 3 to 6: with a rate schedule over the run (lr_decay) the first
  // part would have decayed over its own 3 epochs, so this test runs constant rates; the kill test below
  // resumes the same run, schedule included.
  auto whole = scratch("whole"), parts = scratch("parts");
  auto ref = den::run_fit(options(whole, 6, 0.0, 0.0));
  den::run_fit(options(parts, 3, 0.0, 0.0));
  auto resumed = den::run_fit(options(parts, 6, 0.0, 0.0).resume(true));
  EXPECT_EQ(resumed["resumed_from"], 3);
  EXPECT_EQ(resumed["epochs"], 6);
  expect_identical(model_tensors(whole), model_tensors(parts));
  EXPECT_EQ(ref["psnr_db"].get<double>(), resumed["psnr_db"].get<double>());
  fs::remove_all(whole);
  fs::remove_all(parts);
}

TEST_F(Resume, ResumeAfterSigkillEqualsUninterrupted) {
#ifndef DEN_CLI_PATH
  GTEST_SKIP() << "built without the den program (DEN_BUILD_CLI=OFF): nothing to kill";
#else
  auto whole = scratch("whole_kill"), killed = scratch("killed");
  const int64_t epochs = 40;
  // den fit's default light hold-out (0.5): its hidden sets come from the checkpointed generator too.
  den::run_fit(options(whole, epochs, 0.5));
  fs::create_directories(killed);
  std::vector<std::string> args = {DEN_CLI_PATH, "--threads", "2", "fit", "--out", killed.string(), "--nc", "3",
                                   "--epochs", std::to_string(epochs), "--batch-size", "256", "--seed", "5",
                                   "--no-progress", "--test-images", "8"};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid;
  ASSERT_EQ(posix_spawn(&pid, DEN_CLI_PATH, nullptr, nullptr, argv.data(), environ), 0);
  // Kill it as soon as a checkpoint exists: mid-run, with most epochs still to go.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (!fs::exists(killed / "checkpoint.pt") && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  ASSERT_TRUE(fs::exists(killed / "checkpoint.pt")) << "the child wrote no checkpoint";
  ::kill(pid, SIGKILL);
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status)) << "the child finished before it could be killed: the test proves nothing";
  auto resumed = den::run_fit(options(killed, epochs, 0.5).resume(true));
  EXPECT_GT(resumed["resumed_from"].get<int64_t>(), 0);
  EXPECT_LT(resumed["resumed_from"].get<int64_t>(), epochs);
  expect_identical(model_tensors(whole), model_tensors(killed));
  fs::remove_all(whole);
  fs::remove_all(killed);
#endif
}

TEST_F(Resume, RefusesOtherOptionsAndSaysWhatDiffers) {
  auto out = scratch("refuse");
  den::run_fit(options(out, 2));
  try {
    den::run_fit(options(out, 4).n_c(4).resume(true));
    FAIL() << "resuming with another n_c was accepted";
  } catch (const c10::Error& e) {
    const std::string msg = e.what_without_backtrace();
    EXPECT_NE(msg.find("n_c: checkpoint 3, now 4"), std::string::npos) << msg;
  }
  try {
    auto o = options(out, 4).resume(true);
    o.trainer(den::TrainerOptions(o.trainer()).lr(0.5));
    den::run_fit(o);
    FAIL() << "resuming with another learning rate was accepted";
  } catch (const c10::Error& e) {
    EXPECT_NE(std::string(e.what_without_backtrace()).find("lr:"), std::string::npos);
  }
  fs::remove_all(out);
}

TEST_F(Resume, CheckpointWriteIsAtomic) {
  // save_checkpoint writes checkpoint.pt.tmp, syncs it and renames it over checkpoint.pt. Injected failure: the
  // temporary path is made a directory, so the archive cannot be opened there (we may run as root: permissions
  // would not stop the write, a directory does). The resumed run must fail at its first checkpoint and leave
  // the previous checkpoint byte for byte as it was, and loadable.
  auto out = scratch("atomic");
  den::run_fit(options(out, 2));
  const auto ckpt = out / "checkpoint.pt", tmp = out / "checkpoint.pt.tmp";
  ASSERT_TRUE(fs::exists(ckpt));
  EXPECT_FALSE(fs::exists(tmp)) << "a successful write leaves no temporary behind";
  const std::string before = file_bytes(ckpt);
  ASSERT_GT(before.size(), 0u);
  const auto tensors_before = model_tensors(out);

  ASSERT_TRUE(fs::create_directory(tmp));
  try {
    den::run_fit(options(out, 4).resume(true));
    FAIL() << "the checkpoint write into a directory did not fail: nothing was interrupted";
  } catch (const c10::Error& e) {
    const std::string msg = e.what_without_backtrace();
    std::cout << "[ injected ] " << msg << std::endl;
    EXPECT_NE(msg.find("checkpoint.pt.tmp"), std::string::npos) << "failed, but not at the injected write: " << msg;
  }
  EXPECT_TRUE(fs::is_directory(tmp));
  EXPECT_EQ(file_bytes(ckpt), before) << "the failed write touched the previous checkpoint";
  expect_identical(model_tensors(out), tensors_before);

  // The obstacle removed, the same resume goes through (from epoch 2: the checkpoint was intact) and replaces
  // the checkpoint, leaving no temporary.
  fs::remove(tmp);
  auto resumed = den::run_fit(options(out, 4).resume(true));
  EXPECT_EQ(resumed["resumed_from"], 2);
  EXPECT_NE(file_bytes(ckpt), before);
  EXPECT_FALSE(fs::exists(tmp));
  fs::remove_all(out);
}

}  // namespace
