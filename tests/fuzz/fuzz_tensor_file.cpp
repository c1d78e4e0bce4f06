// RGL tensor files (den/io/tensor_file.h) and the measured materials made from them (den/brdf/rgl_material.h).
#include "fuzz_support.h"

#include <den/brdf/rgl_material.h>
#include <den/io/tensor_file.h>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = den::fuzz::scratch() / "input.bsdf";
  den::fuzz::write_bytes(path, data, size);
  den::fuzz::expect_clean(path, [&] { den::read_tensor_file(path.string()); });
  den::fuzz::expect_clean(path, [&] { den::RglMaterial::load(path.string()); });
  return 0;
}
