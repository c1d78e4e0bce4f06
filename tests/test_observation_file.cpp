// Observations larger than memory (den/data/observation_file.h): prepared observations written once, chunk by
// chunk, and streamed point records at a time; every row read back bit for bit; a fit from the mapping matches the in-memory fit
// to 1e-6 dB; a truncated or foreign file is refused naming the file and the field; an unfinished writer leaves
// nothing behind.
#include "test_support.h"

#include <den/data/observation_file.h>
#include <den/data/synthetic.h>
#include <den/train/init.h>
#include <den/train/trainer.h>
#include <den/util/blas.h>

#include <fstream>

namespace {
namespace fs = std::filesystem;

/// A synthetic capture with every optional term (shadowing, Fresnel: i and o lookups, schlick).
den::PreparedObservations capture(torch::ScalarType dtype = torch::kFloat32) {
  auto c = den::make_synthetic_capture(den::SyntheticOptions().resolution(24).m(16).dtype(dtype).noise_sigma(0.01));
  return den::prepare(c.obs, c.brdf);
}

void expect_same_rows(const den::PreparedObservations& a, const den::PreparedObservations& b) {
  auto pairs = std::vector<std::pair<torch::Tensor, torch::Tensor>>{
      {a.target, b.target},   {a.radiance, b.radiance},       {a.rho_obs, b.rho_obs},
      {a.dm_weight, b.dm_weight}, {a.mask, b.mask},           {a.cosines, b.cosines},
      {a.terms.h.index, b.terms.h.index}, {a.terms.h.weight, b.terms.h.weight},
      {a.terms.i.index, b.terms.i.index}, {a.terms.o.weight, b.terms.o.weight},
      {a.terms.schlick, b.terms.schlick}, {a.terms.cos_h, b.terms.cos_h}};
  for (size_t k = 0; k < pairs.size(); ++k) {
    ASSERT_EQ(pairs[k].first.defined(), pairs[k].second.defined()) << "field " << k;
    if (pairs[k].first.defined()) EXPECT_TRUE(torch::equal(pairs[k].first, pairs[k].second)) << "field " << k;
  }
}

TEST(ObservationFile, RowsReadBackBitForBit) {
  den::test::TempDir dir("den_obsfile");
  const auto data = capture();
  ASSERT_TRUE(data.terms.i.index.defined() && data.terms.schlick.defined());  // every optional field is stored
  const auto path = (dir.path / "obs.denobs").string();
  den::write_observation_file(path, data);
  auto file = den::ObservationFile::open(path);
  EXPECT_EQ(file->n_p(), data.n_p());
  EXPECT_EQ(file->m(), data.m());
  EXPECT_EQ(file->n_values(), data.n_values());
  EXPECT_EQ(file->max_valid_per_point(), den::InMemoryObservations(data).max_valid_per_point());
  EXPECT_TRUE(den::same_model_terms(file->options(), data.terms.options));
  auto points = torch::randperm(data.n_p(), torch::kInt64).narrow(0, 0, 100);
  expect_same_rows(file->rows(points), data.select(points));
  expect_same_rows(file->range(7, 311), data.select(torch::arange(7, 311, torch::kInt64)));
}

TEST(ObservationFile, ChunkedWritingGivesTheFileOfOneWrite) {
  den::test::TempDir dir("den_obsfile");
  const auto data = capture();
  const auto whole = (dir.path / "whole.denobs").string(), parts = (dir.path / "parts.denobs").string();
  den::write_observation_file(whole, data);
  den::ObservationFileWriter w(parts, data.n_p(), data);
  for (int64_t s = 0; s < data.n_p(); s += 100)
    w.append(data.select(torch::arange(s, std::min(data.n_p(), s + 100), torch::kInt64)));
  w.finish();
  EXPECT_EQ(den::ObservationFile::open(whole)->hash(), den::ObservationFile::open(parts)->hash());
  std::ifstream a(whole, std::ios::binary), b(parts, std::ios::binary);
  EXPECT_TRUE(std::equal(std::istreambuf_iterator<char>(a), {}, std::istreambuf_iterator<char>(b)));
}

TEST(ObservationFile, FitFromTheMappingMatchesTheFitInMemory) {
  den::limit_blas_threads();
  at::set_num_threads(2);
  den::test::TempDir dir("den_obsfile");
  const auto data = capture();
  const auto path = (dir.path / "obs.denobs").string();
  den::write_observation_file(path, data);
  auto file = den::ObservationFile::open(path);
  auto run = [&](const den::ObservationSource& source) {
    auto init = den::initialise_basis(source, 3, 0.04, den::InitOptions().seed(1));
    torch::manual_seed(4);
    den::Den model(den::DenOptions(3, 3).brdf(source.options()));
    model->set_basis(init.B);
    auto r = den::fit(model, source, den::TrainerOptions().epochs(4).seconds(0).batch_size(128).seed(2));
    return std::make_pair(r, model->rp->B.detach().clone());
  };
  auto [in_memory, B_memory] = run(den::InMemoryObservations(data));
  auto [mapped, B_mapped] = run(*file);
  // The same rows in the same order: the same arithmetic (measured: bit for bit, 35.652564759774911 dB both;
  // bound 1e-6 dB).
  EXPECT_NEAR(mapped.psnr_db, in_memory.psnr_db, 1e-6);
  EXPECT_TRUE(torch::allclose(B_mapped, B_memory, 1e-6, 0.0));
  EXPECT_GT(in_memory.psnr_db, in_memory.history.front().psnr_db);  // it trained
}

TEST(ObservationFile, DamagedFilesAreRefusedNamingTheFileAndField) {
  den::test::TempDir dir("den_obsfile");
  const auto data = capture();
  const auto path = (dir.path / "obs.denobs").string();
  den::write_observation_file(path, data);
  const auto size = fs::file_size(path);
  const auto cut = (dir.path / "cut.denobs").string();
  fs::copy_file(path, cut);
  fs::resize_file(cut, size - 5000);
  den::test::expect_error_with([&] { den::ObservationFile::open(cut); },
                               {cut, "records", "lie outside the file", "truncated"});
  const auto foreign = (dir.path / "foreign.denobs").string();
  den::test::write_text(foreign, "not an observation file at all, but long enough to hold a header");
  den::test::expect_error_with([&] { den::ObservationFile::open(foreign); }, {foreign, "magic DENOBS02"});
  den::test::expect_error_with([&] { den::ObservationFile::open((dir.path / "none").string()); },
                               {"none", "cannot open"});
}

TEST(ObservationFile, UnfinishedWriterLeavesNothingBehind) {
  den::test::TempDir dir("den_obsfile");
  const auto data = capture();
  const auto path = (dir.path / "obs.denobs").string();
  {
    den::ObservationFileWriter w(path, data.n_p(), data);
    w.append(data.select(torch::arange(0, 10, torch::kInt64)));
    den::test::expect_error_with([&] { w.finish(); }, {path, "10 of", "points appended"});
  }
  EXPECT_FALSE(fs::exists(path));
  EXPECT_FALSE(fs::exists(path + ".tmp"));
}
}  // namespace
