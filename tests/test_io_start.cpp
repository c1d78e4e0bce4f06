// den fit --io-start (train/app/io_start.h): DEN started from the tables of IO's alternations from the same
// k-means start. The tables must be IO's own from that start, the fit must say what IO did, and the option must
// refuse where it does not apply. Validated, the tables must be scored on the training images IO does not fit,
// and only tables that score better than the k-means start's may start DEN.
#include "test_support.h"

#include <den/data/synthetic.h>
#include <den/train/app/io_start.h>
#include <den/train/app/run.h>
#include <den/modules/loss.h>
#include <den/modules/reprojection_function.h>
#include <den/train/baselines/io.h>

namespace {

struct Start {
  den::PreparedObservations train;
  den::InitResult init;
  den::TabulatedSvbrdf model;  ///< the DEN model IO starts (F0 0.04)
};

Start kmeans_start_of_the_builtin_capture(den::InitMethod method = den::InitMethod::KMeans) {
  auto s = den::make_synthetic_capture(den::SyntheticOptions().n_c(3));
  Start out;
  out.train = den::prepare(s.obs, s.brdf);
  out.init = den::initialise_basis(out.train, 3, 0.04, den::InitOptions().method(method).seed(0));
  out.model = den::TabulatedSvbrdf::neutral(3, out.train.channels(), out.train.terms.options, 0.04);
  return out;
}

TEST(IoStart, TablesAreIosAfterItsAlternationsFromTheKmeansStart) {
  const auto s = kmeans_start_of_the_builtin_capture();
  const auto started = den::io_start(s.train, s.init, s.model, den::IoStartOptions(3));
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
  expect_error_with([&] { den::io_start(s.train, s.init, s.model, den::IoStartOptions(0)); },
                    {"alternations must be >= 1"});
  expect_error_with([&] { den::io_start(s.train, s.init, s.model, den::IoStartOptions(2).seconds(-1)); },
                    {"seconds must be >= 0"});
  const auto r = kmeans_start_of_the_builtin_capture(den::InitMethod::Random);
  expect_error_with([&] { den::io_start(r.train, r.init, r.model, den::IoStartOptions(2)); }, {"random start"});
}

/// The validated start's split, written out here: every 4th training image validates, the others are fitted.
std::pair<std::vector<int64_t>, std::vector<int64_t>> fit_and_validation_images(int64_t m) {
  std::vector<int64_t> fit, validate;
  for (int64_t j = 0; j < m; ++j) (j % 4 == 3 ? validate : fit).push_back(j);
  return {fit, validate};
}

TEST(IoStart, ValidatedScoresTablesOnTheImagesIoDoesNotFitAndKeepsIosOwn) {
  const auto s = kmeans_start_of_the_builtin_capture();
  const auto started = den::io_start(s.train, s.init, s.model, den::IoStartOptions(4).validation_every(4));
  const auto [fit_images, validation_images] = fit_and_validation_images(s.train.m());
  const auto fit_on = s.train.select_images(fit_images);
  const auto validate = s.train.select_images(validation_images).to(torch::kFloat64);
  EXPECT_EQ(started.validation_images, static_cast<int64_t>(validation_images.size()));
  // The first score: the k-means tables under each point's exact weights from the fitted images alone (IO's
  // first z step, run here on its own), rendered unfused on the validating images.
  const auto z0 = torch::one_hot(s.init.labels, 3).to(torch::kFloat64);
  const auto z_step = den::fit_io_from(fit_on, s.init.B, z0, den::BaselineOptions().n_c(3).f0(0.04),
                                       den::IoOptions().update_tables(false));
  const den::TabulatedSvbrdf kmeans_tables(s.init.B.to(torch::kFloat64), 0.04, validate.terms.options);
  const auto first = den::squared_error(den::reprojection(z_step->weights(), kmeans_tables, validate), validate);
  ASSERT_GE(started.validation_mse.size(), 2u);
  EXPECT_NEAR(started.validation_mse.front(), first.mse().item<double>(), 1e-9 * started.validation_mse.front());
  // On this noise-free capture IO's tables predict the other lights better than the k-means start's: adopted,
  // and the tables kept are IO's after the best-scoring number of table steps, on the fitted images only.
  ASSERT_TRUE(started.adopted);
  const auto best = std::min_element(started.validation_mse.begin(), started.validation_mse.end());
  EXPECT_EQ(started.table_steps, best - started.validation_mse.begin());
  EXPECT_GE(started.table_steps, 1);
  EXPECT_LT(*best, started.validation_mse.front());
  const auto io = den::fit_io_from(fit_on, s.init.B, z0,
                                   den::BaselineOptions().n_c(3).max_iterations(started.table_steps).f0(0.04));
  EXPECT_TRUE(torch::equal(started.B, io->state().at("B").to(s.init.B.scalar_type())));
  // At most 4 alternations' tables scored (5 z steps), the last without a table step after it.
  EXPECT_LE(started.validation_mse.size(), 5u);
  EXPECT_LE(started.alternations, 5);
}

TEST(IoStart, ValidatedStopsWhenTheScoreStopsRisingAndKeepsTheBestTablesNotTheLast) {
  // Few noisy lights: IO's tables soon fit the noise, and the score of the held-back images turns down.
  auto capture = den::make_synthetic_capture(den::SyntheticOptions().n_c(3).noise_sigma(0.05).m(16).n_points(300));
  const auto train = den::prepare(capture.obs, capture.brdf);
  const auto init = den::initialise_basis(train, 3, 0.04, den::InitOptions().seed(0));
  const auto model = den::TabulatedSvbrdf::neutral(3, 3, train.terms.options);
  const auto started = den::io_start(train, init, model, den::IoStartOptions(30).validation_every(4).patience(2));
  EXPECT_EQ(started.stop_reason, "validation");
  ASSERT_TRUE(started.adopted);
  // Two scores after the best, neither below it, then the stop.
  const auto& v = started.validation_mse;
  ASSERT_EQ(static_cast<int64_t>(v.size()), started.table_steps + 1 + 2);
  EXPECT_GE(v[started.table_steps + 1], v[started.table_steps]);
  EXPECT_GE(v[started.table_steps + 2], v[started.table_steps]);
  // The tables kept are IO's after the best count of table steps on the fitted images, not the last ones.
  const auto fit_on = train.select_images(fit_and_validation_images(train.m()).first);
  const auto z0 = torch::one_hot(init.labels, 3).to(torch::kFloat64);
  auto io_after = [&](int64_t steps) {
    return den::fit_io_from(fit_on, init.B, z0, den::BaselineOptions().n_c(3).max_iterations(steps).f0(0.04))
        ->state()
        .at("B")
        .to(init.B.scalar_type());
  };
  EXPECT_TRUE(torch::equal(started.B, io_after(started.table_steps)));
  EXPECT_FALSE(torch::allclose(started.B, io_after(started.table_steps + 2)));
}

TEST(IoStart, ValidatedKeepsTheKmeansTablesWhereIosScoreNoBetter) {
  const auto s = kmeans_start_of_the_builtin_capture();
  // A gain no tables can show (the score would have to fall to zero): DEN keeps its own start, exactly.
  const auto kept = den::io_start(s.train, s.init, s.model,
                                  den::IoStartOptions(3).validation_every(4).min_validation_gain(1.0));
  EXPECT_FALSE(kept.adopted);
  EXPECT_EQ(kept.table_steps, 0);
  EXPECT_TRUE(torch::equal(kept.B, s.init.B));
  EXPECT_FALSE(kept.validation_mse.empty());
  using den::test::expect_error_with;
  expect_error_with([&] { den::io_start(s.train, s.init, s.model, den::IoStartOptions(2).validation_every(1)); },
                    {"validation_every must be 0 (none) or >= 2"});
  expect_error_with(
      [&] { den::io_start(s.train, s.init, s.model, den::IoStartOptions(2).validation_every(4).patience(0)); },
                    {"patience must be >= 1"});
  expect_error_with(
      [&] { den::io_start(s.train, s.init, s.model, den::IoStartOptions(2).validation_every(s.train.m())); },
                    {"leaves too few to fit"});
}

TEST(IoStart, PatienceEndsIoAfterThatManyScoresWithoutABetterOne) {
  den::BestScore two(2);
  EXPECT_TRUE(two.add(3.0));
  EXPECT_TRUE(two.add(2.0));   // better: the best is now the second
  EXPECT_TRUE(two.add(2.5));   // one not better
  EXPECT_TRUE(two.add(1.5));   // better again: the count starts over
  EXPECT_TRUE(two.add(1.5));   // a tie is not better ...
  EXPECT_FALSE(two.add(1.6));  // ... and the second in a row ends it
  EXPECT_TRUE(two.patience_ran_out());
  EXPECT_EQ(two.best_index(), 3);
  EXPECT_EQ(two.best(), 1.5);
  den::BestScore one(1);
  EXPECT_TRUE(one.add(1.0));
  EXPECT_FALSE(one.add(1.0));
  EXPECT_EQ(one.best_index(), 0);
}

TEST(IoStart, IoStopsWhereItsZStepHookSaysSoWithTheTablesTheHookSaw) {
  const auto s = kmeans_start_of_the_builtin_capture();
  const auto z0 = torch::one_hot(s.init.labels, 3).to(torch::kFloat64);
  std::vector<torch::Tensor> seen;
  const auto io = den::fit_io_from(s.train, s.init.B, z0, den::BaselineOptions().n_c(3).max_iterations(10).f0(0.04),
                                   den::IoOptions().after_z_step([&](const torch::Tensor& B, const torch::Tensor&) {
                                     seen.push_back(B.clone());
                                     return seen.size() < 3;
                                   }));
  ASSERT_EQ(seen.size(), 3u);
  EXPECT_EQ(io->stop_reason, "caller");
  EXPECT_EQ(io->iterations, 3);
  EXPECT_TRUE(torch::equal(seen[0], s.init.B.to(torch::kFloat64)));  // the first z step is under the start's tables
  EXPECT_FALSE(torch::equal(seen[1], seen[0]));                      // a table step between the calls
  EXPECT_TRUE(torch::equal(io->state().at("B"), seen[2]));          // stopped before the third table step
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
  expect_error_with([&] { den::run_fit(den::RunOptions().io_start(2).method(den::Method::Io).progress(false)); },
                    {"--io-start", "does not apply to --method io"});
  expect_error_with(
      [&] { den::run_fit(den::RunOptions().io_start(2).init(den::InitMethod::Random).progress(false)); },
      {"--init random"});
  expect_error_with([&] { den::run_fit(den::RunOptions().io_start(-2).progress(false)); },
                    {"must be auto or >= 0"});
}

TEST(IoStart, DenFitRecordsTheValidatedStartsScoresWhereItApplies) {
  const auto quick = den::TrainerOptions().epochs(2).seconds(30);
  const auto j = den::run_fit(den::RunOptions().io_start(den::kIoStartAuto).trainer(quick).progress(false));
  ASSERT_TRUE(j.contains("io_start"));
  const auto& s = j["io_start"];
  EXPECT_TRUE(s["validated"].get<bool>());
  EXPECT_EQ(s["asked"].get<std::string>(), "auto");
  EXPECT_LE(s["seconds"].get<double>(), 15.0 * 1.05);  // within half the budget
  const auto scores = s["validation_psnr_db"].get<std::vector<double>>();
  ASSERT_FALSE(scores.empty());
  EXPECT_LE(static_cast<int64_t>(scores.size()), s["alternations"].get<int64_t>());
  // The built-in capture's 35 training images: 8 validate.
  EXPECT_EQ(s["validation_images"].get<int64_t>(), j["n_train_images"].get<int64_t>() / 4);
  // On this noise-free capture IO's scores rise (29.6 -> 66.6 dB measured): adopted, at the best-scoring step.
  ASSERT_TRUE(s["adopted"].get<bool>());
  const auto steps = s["table_steps"].get<int64_t>();
  EXPECT_GE(steps, 1);
  ASSERT_LT(steps, static_cast<int64_t>(scores.size()));
  EXPECT_EQ(*std::max_element(scores.begin(), scores.end()), scores[steps]);
  // Where it does not apply, auto leaves DEN's start alone: no budget to size IO or one under
  // kIoStartAutoMinSeconds, a random start, another method; none of them is refused.
  const auto auto_start = den::RunOptions().io_start(den::kIoStartAuto).progress(false);
  const auto no_budget = den::run_fit(den::RunOptions(auto_start).trainer(den::TrainerOptions().epochs(1).seconds(0)));
  EXPECT_FALSE(no_budget.contains("io_start"));
  const auto short_budget = den::run_fit(den::RunOptions(auto_start).trainer(
      den::TrainerOptions().epochs(1).seconds(0.99 * den::kIoStartAutoMinSeconds)));
  EXPECT_FALSE(short_budget.contains("io_start"));
  const auto one_epoch = den::TrainerOptions().epochs(1).seconds(30);
  EXPECT_FALSE(den::run_fit(den::RunOptions(auto_start).init(den::InitMethod::Random).trainer(one_epoch))
                   .contains("io_start"));
  EXPECT_FALSE(den::run_fit(den::RunOptions(auto_start).method(den::Method::Io).trainer(one_epoch)).contains("io_start"));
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
