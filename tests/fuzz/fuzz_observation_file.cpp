// Observation files (den/data/observation_file.h): what a fit streams its observations from. The harness writes
// two valid files of a small synthetic capture at start (float32 values, and half precision) into the corpus
// folder as seeds, then opens each input both ways (Read, Map) and reads every record, a range and a gather.
#include "fuzz_support.h"

#include <den/data/observation_file.h>
#include <den/data/synthetic.h>

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
  auto c = den::make_synthetic_capture(den::SyntheticOptions().resolution(6).m(4).noise_sigma(0.01));
  const auto data = den::prepare(c.obs, c.brdf);
  const auto seed = den::fuzz::scratch() / "seed.denobs";
  for (const bool half : {false, true}) {
    den::write_observation_file(seed.string(), data, half);
    den::fuzz::write_seed(*argc, *argv, half ? "seed-half.denobs" : "seed.denobs", den::fuzz::read_bytes(seed));
  }
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = den::fuzz::scratch() / "input.denobs";
  den::fuzz::write_bytes(path, data, size);
  for (const auto access : {den::ObservationFile::Access::Read, den::ObservationFile::Access::Map}) {
    den::fuzz::expect_clean(path, [&] {
      auto file = den::ObservationFile::open(path.string(), access);
      const int64_t n = std::min<int64_t>(file->n_p(), 64);
      file->range(0, n);
      file->rows(torch::arange(n - 1, -1, -1, torch::kInt64));
    });
  }
  return 0;
}
