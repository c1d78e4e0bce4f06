#pragma once
// A Bernoulli pattern drawn fast: the light hold-out's per-batch mask (train/trainer.h).
//
// torch::rand draws one 32-bit Mersenne Twister number per entry, on one thread, which makes it a large share of
// a batch's preparation (tens of thousands of entries per batch; den bench epoch measures it). Here one 64-bit
// number is drawn from the generator per call, and each entry's number is SplitMix64's output for its index in
// a stream seeded by it (Steele, Lea and Flood 2014: the state seed + (i + 1) * 0x9E3779B97F4A7C15 through its
// finaliser), which any thread computes for any entry: the same pattern at any thread count, and the generator
// advances by one draw per call, as a checkpoint saves it.
#include <ATen/core/Generator.h>
#include <torch/torch.h>

namespace den {

/// bool [rows, cols]: each entry true with probability `fraction` (in [0, 1]; 0: none, 1: all), independently.
torch::Tensor random_mask(int64_t rows, int64_t cols, double fraction, at::Generator& gen);

}  // namespace den
