// MATLAB .mat files (den/io/mat.h): DiLiGenT's Normal_gt.mat.
#include "fuzz_support.h"

#include <den/io/mat.h>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = den::fuzz::scratch() / "input.mat";
  den::fuzz::write_bytes(path, data, size);
  den::fuzz::expect_clean(path, [&] {
    for (const auto& name : den::mat_variable_names(path.string())) den::read_mat_array(path.string(), name);
  });
  den::fuzz::expect_clean(path, [&] { den::read_mat_array(path.string(), "Normal_gt"); });
  return 0;
}
