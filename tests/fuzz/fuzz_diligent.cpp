// DiLiGenT folders (den/data/diligent.h): the fuzzer's first byte picks which file of a tiny valid folder its
// other bytes replace (filenames.txt, light_directions.txt, light_intensities.txt, mask.png, an image, or
// Normal_gt.mat); load_diligent then reads the folder. Errors must name a file of the folder.
#include "fuzz_capture_folder.h"

#include <den/data/diligent.h>

#include <array>

namespace {

const std::array<const char*, 6> kFiles = {"filenames.txt", "light_directions.txt", "light_intensities.txt",
                                           "mask.png", "img3.png", "Normal_gt.mat"};
std::filesystem::path folder;
std::array<std::string, kFiles.size()> originals;

}  // namespace

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
  folder = den::fuzz::tiny_diligent_folder();
  for (size_t i = 0; i < kFiles.size(); ++i) {
    originals[i] = den::fuzz::read_bytes(folder / kFiles[i]);
    den::fuzz::write_seed(*argc, *argv, std::string("seed-") + kFiles[i], std::string(1, char(i)) + originals[i]);
  }
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const size_t which = data[0] % kFiles.size();
  const auto path = folder / kFiles[which];
  den::fuzz::write_bytes(path, data + 1, size - 1);
  den::fuzz::expect_clean(folder, [&] { den::load_diligent(folder.string()); });
  const auto& o = originals[which];
  den::fuzz::write_bytes(path, reinterpret_cast<const uint8_t*>(o.data()), o.size());
  return 0;
}
