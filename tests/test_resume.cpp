// Checkpoints: N epochs, stop, resume, N more gives the same tensors as 2N epochs uninterrupted, also after the
// process was killed with SIGKILL mid-run; resuming with other options is refused with what differs; a checkpoint
// write that fails leaves the previous checkpoint intact.
#include "checkpoint_support.h"

#include <gtest/gtest.h>

#include <den/util/blas.h>

#include <den/train/checkpoint.h>
#include <den/train/fingerprint.h>
#include <den/train/app/run.h>

#include <ATen/CPUGeneratorImpl.h>

#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <sstream>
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
      den::TrainerOptions().epochs(epochs).seconds(0).batch_size(256).seed(5).light_holdout(light_holdout).lr_decay(lr_decay));
}

using den::test::expect_identical;
using den::test::file_bytes;
const auto& model_tensors = den::test::checkpoint_tensors;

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
                                   "--epochs", std::to_string(epochs), "--seconds", "0", "--batch-size", "256", "--seed", "5",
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

namespace {

struct SmallRun {
  den::Den model;
  std::unique_ptr<torch::optim::Adam> optimiser;
  at::Generator generator = at::detail::createCPUGenerator(3);
  explicit SmallRun(int64_t n_c) : model(den::TabulatedSvbrdf::neutral(n_c, 3)) {
    optimiser = std::make_unique<torch::optim::Adam>(model->parameters(), torch::optim::AdamOptions(1e-3));
    auto loss = torch::zeros({});
    for (auto& p : model->parameters()) loss = loss + p.square().sum();
    loss.backward();
    optimiser->step();
  }
  std::vector<torch::Tensor> tensors() {
    std::vector<torch::Tensor> t;
    for (const auto& p : model->named_parameters()) t.push_back(p.value().clone());
    for (const auto& b : model->named_buffers()) t.push_back(b.value().clone());
    return t;
  }
};

TEST(CheckpointLoad, AnotherModelsCheckpointIsRefusedAndNothingLoaded) {
  auto dir = scratch("other_model");
  fs::create_directories(dir);
  const auto path = (dir / "checkpoint.pt").string();
  const den::Fingerprint fp{{"data", "x"}};
  SmallRun three(3), four(4);
  den::CheckpointMeta meta;
  meta.fingerprint = fp;
  den::save_checkpoint(path, three.model, *three.optimiser, three.generator, meta);
  const auto before = four.tensors();
  const auto rng_before = four.generator.get_state();
  try {
    den::load_checkpoint(path, four.model, *four.optimiser, four.generator, fp);
    FAIL() << "a checkpoint of 3 bases was loaded into a model of 4";
  } catch (const c10::Error& e) {
    const std::string msg = e.what_without_backtrace();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_NE(msg.find("nothing was loaded"), std::string::npos) << msg;
  }
  expect_identical(four.tensors(), before);
  EXPECT_TRUE(torch::equal(four.generator.get_state(), rng_before));
  EXPECT_THROW(den::load_model_state(path, four.model), c10::Error);
  expect_identical(four.tensors(), before);
  fs::remove_all(dir);
}

TEST(CheckpointLoad, TruncatedCheckpointIsRefusedNamingIt) {
  auto dir = scratch("truncated");
  fs::create_directories(dir);
  const auto path = (dir / "checkpoint.pt").string();
  SmallRun run(3);
  den::CheckpointMeta meta;
  den::save_checkpoint(path, run.model, *run.optimiser, run.generator, meta);
  const std::string whole = file_bytes(path);
  const auto before = run.tensors();
  for (size_t keep : {size_t(0), size_t(10), whole.size() / 2, whole.size() - 1}) {
    std::ofstream(path, std::ios::binary | std::ios::trunc) << whole.substr(0, keep);
    try {
      den::load_checkpoint(path, run.model, *run.optimiser, run.generator, {});
      FAIL() << "a checkpoint cut to " << keep << " bytes was loaded";
    } catch (const c10::Error& e) {
      EXPECT_NE(std::string(e.what_without_backtrace()).find(path), std::string::npos);
    }
    expect_identical(run.tensors(), before);
  }
  fs::remove_all(dir);
}

// The checkpoint fingerprint built from the options' JSON (train/fingerprint.h) holds the text checkpoints were
// always written with: fingerprint_by_hand spells each value out as the trainer wrote it, so that a checkpoint
// written before resumes.
std::string fingerprint_text17(double v) {
  std::ostringstream os;
  os.precision(17);
  os << v;
  return os.str();
}

/// The fingerprint as the trainer wrote it field by field.
den::Fingerprint fingerprint_by_hand(const den::Den& model, const std::string& data, const den::TrainerOptions& o) {
  den::Fingerprint f = o.fingerprint();
  f["data"] = data;
  const auto& m = model->options;
  f["n_c"] = std::to_string(model->n_c());
  f["channels"] = std::to_string(model->channels());
  const auto& b = model->svbrdf().options();
  f["n_s"] = std::to_string(b.n_s());
  f["n_t"] = std::to_string(b.n_t());
  f["shadowing"] = std::to_string(b.shadowing());
  f["fresnel"] = std::to_string(b.fresnel());
  f["colocated"] = std::to_string(b.colocated());
  f["f0"] = fingerprint_text17(model->svbrdf().given_f0());
  f["trainable_dm"] = std::to_string(m.trainable_dm());
  f["exact_shadowing"] = std::to_string(m.reprojection().exact_shadowing());
  f["dtype"] = c10::toString(model->rp->B.scalar_type());
  f["batch_size"] = std::to_string(o.batch_size());
  f["lr"] = fingerprint_text17(o.lr());
  f["lr_basis"] = fingerprint_text17(o.lr_basis());
  f["seed"] = std::to_string(o.seed());
  f["smoothness"] = fingerprint_text17(o.smoothness());
  if (o.light_holdout() > 0) f["light_holdout"] = fingerprint_text17(o.light_holdout());
  if (o.lr_decay() > 0) f["lr_decay"] = fingerprint_text17(o.lr_decay());
  if (o.half_observations()) f["observations"] = "half";
  return f;
}

TEST(CheckpointFingerprint, IsTheTextTheTrainerAlwaysWrote) {
  const auto pc = den::load_prepared_capture(den::RunOptions().progress(false));
  const den::InMemoryObservations data(pc.split.prep_train);
  std::vector<std::pair<den::Den, den::TrainerOptions>> cases;
  cases.emplace_back(den::Den(den::TabulatedSvbrdf::neutral(3, 3, den::BrdfOptions())), den::TrainerOptions());
  cases.emplace_back(den::Den(den::TabulatedSvbrdf::neutral(5, 3, den::BrdfOptions().n_s(31).shadowing(false), 0.1),
                              den::DenOptions().reprojection(den::ReProjectionOptions().exact_shadowing(true))),
                     den::TrainerOptions().light_holdout(0).lr_decay(0).lr(3e-3).lr_basis(0.2).seed(12345678901ull)
                         .batch_size(77).smoothness(1e-4).half_observations(true)
                         .fingerprint(den::Fingerprint{{"test_split", "rotated"}}));
  for (const auto& [model, trainer] : cases) {
    EXPECT_EQ(den::training_fingerprint(model, data, trainer), fingerprint_by_hand(model, data.hash(), trainer));
    auto parallel = trainer;
    parallel.parallel().data_hash = "0123456789abcdef";
    EXPECT_EQ(den::training_fingerprint(model, data, parallel), fingerprint_by_hand(model, "0123456789abcdef", parallel));
  }
}

TEST(CheckpointFingerprint, TextOfEachJsonKind) {
  EXPECT_EQ(den::fingerprint_text(nlohmann::json(true)), "1");
  EXPECT_EQ(den::fingerprint_text(nlohmann::json(int64_t{-3})), "-3");
  EXPECT_EQ(den::fingerprint_text(nlohmann::json(uint64_t{18446744073709551615ull})), "18446744073709551615");
  EXPECT_EQ(den::fingerprint_text(nlohmann::json(0.04)), fingerprint_text17(0.04));
  EXPECT_EQ(den::fingerprint_text(nlohmann::json("kmeans")), "kmeans");
  EXPECT_EQ(den::fingerprint_text(nlohmann::json::array({5, 20})), "[5,20]");
}

}  // namespace
