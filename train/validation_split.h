#pragma once
// The training images' validation split that den's validated steps share (the weights' refinement, the IO start,
// the shadow horizons): every `every`-th image validates (the every-th, the 2 every-th, ...), the others fit.
#include <cstdint>
#include <vector>

namespace den {

struct ValidationSplit {
  std::vector<int64_t> fit;       ///< image (column) indices, ascending
  std::vector<int64_t> validate;  ///< likewise
};

/// The split of m images for `every` >= 2 (the caller checks it).
inline ValidationSplit validation_split(int64_t m, int64_t every) {
  ValidationSplit s;
  for (int64_t j = 0; j < m; ++j) (j % every == every - 1 ? s.validate : s.fit).push_back(j);
  return s;
}

}  // namespace den
