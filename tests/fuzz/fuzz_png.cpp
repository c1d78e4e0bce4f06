// PNG images (den/io/png.h): the DiLiGenT photographs and masks, scene.json's photographs, texture maps.
#include "fuzz_support.h"

#include <den/io/png.h>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = den::fuzz::scratch() / "input.png";
  den::fuzz::write_bytes(path, data, size);
  den::fuzz::expect_clean(path, [&] { den::read_png_info(path.string()); });
  den::fuzz::expect_clean(path, [&] { den::read_png(path.string()); });
  return 0;
}
