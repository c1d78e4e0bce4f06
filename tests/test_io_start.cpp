// den fit --io-start (train/app/io_start.h): DEN started from the tables of IO's alternations from the same
// k-means start. The tables must be IO's own from that start, the fit must say what IO did, and the option must
// refuse where it does not apply.
#include "test_support.h"

#include <den/data/synthetic.h>
#include <den/train/app/io_start.h>
#include <den/train/app/run.h>
#include <den/train/baselines/io.h>

namespace {

struct Start {
  den::PreparedObservations train;
  den::InitResult init;
};

Start kmeans_start_of_the_builtin_capture(den::InitMethod method = den::InitMethod::KMeans) {
  auto s = den::make_synthetic_capture(den::SyntheticOptions().n_c(3));
  Start out;
  out.train = den::prepare(s.obs, s.brdf);
  out.init = den::initialise_basis(out.train, 3, 0.04, den::InitOptions().method(method).seed(0));
  return out;
}

TEST(IoStart, TablesAreIosAfterItsAlternationsFromTheKmeansStart) {
  const auto s = kmeans_start_of_the_builtin_capture();
  const auto started = den::io_start(s.train, s.init, den::IoStartOptions(3).f0(0.04));
  const auto z0 = torch::one_hot(s.init.labels, 3).to(torch::kFloat64);
  const auto io = den::fit_io_from(s.train, s.init.B, z0, den::BaselineOptions().n_c(3).max_iterations(3).f0(0.04));
  EXPECT_TRUE(torch::equal(started.B, io->state().at("B").to(s.init.B.scalar_type())));
  EXPECT_EQ(started.B.scalar_type(), s.init.B.scalar_type());
  EXPECT_EQ(started.alternations, io->iterations);
  EXPECT_GE(started.alternations, 1);
  EXPECT_LE(started.alternations, 3);
  EXPECT_FALSE(torch::allclose(started.B, s.init.B));  // the tables moved from the k-means start ...
  EXPECT_LT(started.mse_end, started.mse_start);       // ... to a better fit of the training images
  EXPECT_GT(started.seconds, 0.0);
}

TEST(IoStart, RefusesARandomStartAndBadCounts) {
  const auto s = kmeans_start_of_the_builtin_capture();
  using den::test::expect_error_with;
  expect_error_with([&] { den::io_start(s.train, s.init, den::IoStartOptions(0)); }, {"alternations must be >= 1"});
  expect_error_with([&] { den::io_start(s.train, s.init, den::IoStartOptions(2).seconds(-1)); },
                    {"seconds must be >= 0"});
  const auto r = kmeans_start_of_the_builtin_capture(den::InitMethod::Random);
  expect_error_with([&] { den::io_start(r.train, r.init, den::IoStartOptions(2)); }, {"random start"});
}

TEST(IoStart, DenFitRecordsWhatIoDidAndRefusesWhereItDoesNotApply) {
  const auto quick = den::TrainerOptions().epochs(2).seconds(0);
  const auto j = den::run_fit(den::RunOptions().io_start(2).trainer(quick).progress(false));
  ASSERT_TRUE(j.contains("io_start"));
  const auto& s = j["io_start"];
  EXPECT_EQ(s["asked"].get<int64_t>(), 2);
  EXPECT_EQ(s["alternations"].get<int64_t>(), 2);
  EXPECT_GT(s["psnr_after_db"].get<double>(), s["psnr_before_db"].get<double>());
  EXPECT_TRUE(j["timings"].contains("io_start_s"));
  // DEN's start (its first evaluation, the encoder as seeded) is under IO's tables, not the k-means ones.
  const auto plain = den::run_fit(den::RunOptions().trainer(quick).progress(false));
  EXPECT_FALSE(plain.contains("io_start"));
  EXPECT_NE(j["psnr_init_db"].get<double>(), plain["psnr_init_db"].get<double>());
  using den::test::expect_error_with;
  expect_error_with([&] { den::run_fit(den::RunOptions().io_start(2).method("io").progress(false)); },
                    {"--io-start", "does not apply to --method io"});
  expect_error_with(
      [&] { den::run_fit(den::RunOptions().io_start(2).init(den::InitMethod::Random).progress(false)); },
      {"--init random"});
  expect_error_with([&] { den::run_fit(den::RunOptions().io_start(-1).progress(false)); }, {"must be >= 0"});
}

TEST(IoStart, AResumedFitTakesItsTablesFromTheCheckpointWithoutRunningIo) {
  den::test::TempDir dir;
  const auto run = [&](int64_t epochs, bool resume) {
    return den::run_fit(den::RunOptions()
                            .io_start(2)
                            .out(dir.file("fit"))
                            .resume(resume)
                            .trainer(den::TrainerOptions().epochs(epochs).seconds(0))
                            .progress(false));
  };
  const auto first = run(1, false);
  EXPECT_EQ(first["io_start"]["alternations"].get<int64_t>(), 2);
  const auto resumed = run(2, true);
  EXPECT_EQ(resumed["resumed_from"].get<int64_t>(), 1);
  EXPECT_EQ(resumed["io_start"]["skipped"].get<std::string>(), "resumed");
  EXPECT_FALSE(resumed["io_start"].contains("alternations"));
}

}  // namespace
