// OpenEXR images (den/io/exr.h) and the environment maps read from them (den/render/environment_map.h).
#include "fuzz_support.h"

#include <den/io/exr.h>
#include <den/render/environment_map.h>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = den::fuzz::scratch() / "input.exr";
  den::fuzz::write_bytes(path, data, size);
  den::fuzz::expect_clean(path, [&] { den::read_exr(path.string()); });
  den::fuzz::expect_clean(path, [&] { den::EnvironmentMap::read(path.string()); });
  return 0;
}
