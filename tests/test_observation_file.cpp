// Observations larger than memory (den/data/observation_file.h): prepared observations written once, chunk by
// chunk, and streamed point records at a time, read with pread or from a memory mapping; every row read back bit
// for bit either way; a fit from the file (either access) matches the in-memory fit to 1e-6 dB; the mapping's
// pages leave the resident set as it reads; half-precision storage (den::HalfObservations, the file's
// half_values) rounds within half's precision, refuses values beyond its range, and a file of it trains as the
// in-memory half copy does; a truncated or foreign file is refused naming the file and the field; an unfinished
// writer leaves nothing behind.
#include "test_support.h"

#include <den/data/observation_file.h>
#include <den/data/synthetic.h>
#include <den/train/init.h>
#include <den/train/trainer.h>
#include <den/util/blas.h>

#include <fstream>
#include <iostream>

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
      {a.terms.i.index, b.terms.i.index}, {a.terms.i.weight, b.terms.i.weight},
      {a.terms.o.index, b.terms.o.index}, {a.terms.o.weight, b.terms.o.weight},
      {a.terms.schlick, b.terms.schlick}, {a.terms.inv_cos, b.terms.inv_cos},
      {a.terms.cos_h, b.terms.cos_h}};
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
  auto mapped = den::ObservationFile::open(path, den::ObservationFile::Access::Map);
  expect_same_rows(mapped->rows(points), data.select(points));
  expect_same_rows(mapped->range(7, 311), data.select(torch::arange(7, 311, torch::kInt64)));
}

/// The resident bytes of this process's mapping of `path` (/proc/self/smaps), -1 when it has none.
int64_t mapped_rss_bytes(const std::string& path) {
  std::ifstream smaps("/proc/self/smaps");
  std::string line;
  bool inside = false;
  int64_t rss = -1;
  while (std::getline(smaps, line)) {
    if (!line.empty() && std::isxdigit(static_cast<unsigned char>(line[0])) && line.find(' ') != std::string::npos &&
        line.find('-') < line.find(' '))
      inside = line.size() >= path.size() && line.compare(line.size() - path.size(), path.size(), path) == 0;
    else if (inside && line.rfind("Rss:", 0) == 0)
      rss = std::max<int64_t>(rss, 0) + std::stoll(line.substr(4)) * 1024;
  }
  return rss;
}

TEST(ObservationFile, TheMappingReleasesItsPagesAsItReads) {
  den::test::TempDir dir("den_obsfile");
  auto c = den::make_synthetic_capture(den::SyntheticOptions().resolution(64).m(64).noise_sigma(0.01));
  const auto data = den::prepare(c.obs, c.brdf);
  const auto path = fs::canonical(dir.path).string() + "/obs.denobs";
  den::write_observation_file(path, data);
  const int64_t file_bytes = static_cast<int64_t>(fs::file_size(path));
  const int64_t batch = 2, largest_folio = 2 << 20;  // a PMD-sized folio: the most one fault maps
  ASSERT_GT(file_bytes, 4 * batch * largest_folio);  // large against the bound below
  auto read_all_rows = [&](const den::ObservationFile& f) {
    auto order = torch::randperm(data.n_p(), torch::kInt64);
    for (int64_t s = 0; s < data.n_p(); s += batch) f.rows(order.narrow(0, s, std::min(batch, data.n_p() - s)));
  };
  {
    auto kept = den::ObservationFile::open(path, den::ObservationFile::Access::Map, false);
    read_all_rows(*kept);
    // Without releases the pages of every record read stay in the process: the bound below means something.
    EXPECT_GT(mapped_rss_bytes(path), file_bytes / 2);
  }
  auto released = den::ObservationFile::open(path, den::ObservationFile::Access::Map);
  read_all_rows(*released);
  // Resident at most the last batch's folios.
  const int64_t rss = mapped_rss_bytes(path);
  EXPECT_GE(rss, 0) << "the file is mapped";
  EXPECT_LE(rss, batch * largest_folio) << "of a " << file_bytes << "-byte file";
}

TEST(ObservationFile, HalfPrecisionRoundsWithinHalfsPrecision) {
  const auto data = capture();
  den::HalfObservations half(data);
  EXPECT_EQ(half.dtype(), torch::kFloat32);
  EXPECT_EQ(half.n_values(), data.n_values());
  auto points = torch::arange(0, data.n_p(), torch::kInt64);
  const auto back = half.rows(points);
  auto fields = den::observation_fields(data), rounded = den::observation_fields(back);
  ASSERT_EQ(fields.size(), rounded.size());
  for (size_t k = 0; k < fields.size(); ++k) {
    const auto& [name, a] = fields[k];
    const auto& b = rounded[k].second;
    ASSERT_EQ(name, rounded[k].first);
    EXPECT_EQ(b.scalar_type(), a.scalar_type()) << name;
    if (!a.is_floating_point()) {
      EXPECT_TRUE(torch::equal(a, b)) << name;  // masks and lookup indices unchanged
      continue;
    }
    // Round to nearest: at most half a unit in the last place, 2^-11 relative (2^-24 absolute below half's
    // normal range, 6.1e-5).
    auto bound = (a.abs() * std::ldexp(1.0, -11)).clamp_min(std::ldexp(1.0, -24));
    EXPECT_TRUE(((b - a).abs() <= bound).all().item<bool>()) << name << ": " << (b - a).abs().max().item<double>();
    EXPECT_FALSE(torch::equal(a, b)) << name << " was rounded";
  }
  auto too_bright = data;
  too_bright.target = data.target.clone();
  too_bright.target.view(-1)[5] = 1e5;
  den::test::expect_error_with([&] { den::HalfObservations{too_bright}; }, {"target", "65504"});
  den::test::TempDir dir("den_obsfile");
  const auto path = (dir.path / "bright.denobs").string();
  den::test::expect_error_with([&] { den::write_observation_file(path, too_bright, true); }, {path, "target", "65504"});
  EXPECT_FALSE(fs::exists(path));
}

TEST(ObservationFile, HalfPrecisionFileTrainsAsTheHalfCopyInMemory) {
  den::limit_blas_threads();
  at::set_num_threads(2);
  den::test::TempDir dir("den_obsfile");
  const auto data = capture();
  const auto path = (dir.path / "half.denobs").string(), full = (dir.path / "full.denobs").string();
  den::write_observation_file(path, data, true);
  den::write_observation_file(full, data);
  auto file = den::ObservationFile::open(path);
  EXPECT_TRUE(file->half_values());
  const double ratio = static_cast<double>(fs::file_size(path)) / static_cast<double>(fs::file_size(full));
  std::cout << "half-precision file: " << ratio << " of the float32 file's size\n";
  EXPECT_LT(ratio, 0.6);  // values are most of a record
  den::HalfObservations half(data);
  auto points = torch::randperm(data.n_p(), torch::kInt64).narrow(0, 0, 64);
  expect_same_rows(file->rows(points), half.rows(points));
  auto run = [&](const den::ObservationSource& source) {
    auto init = den::initialise_basis(source, 3, 0.04, den::InitOptions().seed(1));
    torch::manual_seed(4);
    den::Den model(den::TabulatedSvbrdf::neutral(3, 3, source.options()));
    model->set_basis(init.B);
    return den::fit(model, source, den::TrainerOptions().epochs(3).seconds(0).batch_size(128).seed(2));
  };
  const auto from_file = run(*file), from_memory = run(half), from_float = run(den::InMemoryObservations(data));
  EXPECT_NEAR(from_file.psnr_db, from_memory.psnr_db, 1e-6);
  // Rounding the observations changes the fit, slightly: both differ, within 0.5 dB on this noisy capture.
  EXPECT_NE(from_memory.psnr_db, from_float.psnr_db);
  EXPECT_NEAR(from_memory.psnr_db, from_float.psnr_db, 0.5);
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

TEST(ObservationFile, FitFromTheFileMatchesTheFitInMemory) {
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
    den::Den model(den::TabulatedSvbrdf::neutral(3, 3, source.options()));
    model->set_basis(init.B);
    auto r = den::fit(model, source, den::TrainerOptions().epochs(4).seconds(0).batch_size(128).seed(2));
    return std::make_pair(r, model->rp->B.detach().clone());
  };
  auto [in_memory, B_memory] = run(den::InMemoryObservations(data));
  auto [read, B_read] = run(*file);
  auto [mapped, B_mapped] = run(*den::ObservationFile::open(path, den::ObservationFile::Access::Map));
  // The same rows in the same order: the same arithmetic (measured: bit for bit, 35.652564759774911 dB all
  // three; bound 1e-6 dB).
  EXPECT_NEAR(read.psnr_db, in_memory.psnr_db, 1e-6);
  EXPECT_NEAR(mapped.psnr_db, in_memory.psnr_db, 1e-6);
  EXPECT_TRUE(torch::allclose(B_read, B_memory, 1e-6, 0.0));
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
  // A header whose rows disagree with its own shape (the same length, so only the shape differs).
  const auto reshaped = (dir.path / "reshaped.denobs").string();
  {
    std::ifstream in(path, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), {});
    const auto at = bytes.find("\"name\":\"target\",\"offset\":0,\"row_shape\":[16,3]");
    ASSERT_NE(at, std::string::npos);
    bytes[bytes.find("[16,3]", at) + 4] = '2';
    std::ofstream(reshaped, std::ios::binary) << bytes;
  }
  den::test::expect_error_with([&] { den::ObservationFile::open(reshaped); },
                               {reshaped, "field target", "16, 2", "expected [m, channels]"});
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
