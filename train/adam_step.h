#pragma once
// One Adam step over all of an optimiser's parameters in one pass: the training step's optimiser update.
//
// torch::optim::Adam::step runs a dozen ATen operations per parameter tensor (the moments' mul_ and add_ /
// addcmul_, sqrt, a division, add_, addcdiv_), each with its own dispatch and TensorIterator set-up. DEN's encoder
// has 16 small tensors and the tables one, so for its few tens of thousands of parameters that bookkeeping costs
// more than the arithmetic (den bench epoch measures it). adam_step computes the same update per element in one
// loop over every tensor, with the same roundings in the same order (LibTorch 1.13's Adam:
// m <- fma(1 - b1, g, m b1), v <- fma((1 - b2) g, g, v b2), p <- p + (-lr / bc1) m / (sqrt(v) / sqrt(bc2) + eps),
// every constant rounded to the parameter's dtype first), so the parameters and moments are torch's to the bit
// (AdamStep tests). The state stays torch's own (AdamParamState: step, exp_avg, exp_avg_sq), so checkpoints and
// torch::optim serialisation read and write it as they do torch's.
#include <torch/torch.h>

namespace den {

/// Whether adam_step takes the fused path for `adam`: every parameter with a gradient is a contiguous float32 or
/// float64 CPU tensor with a contiguous gradient (and moments, where they exist) of its dtype, and every group has
/// weight_decay 0 and amsgrad off. Otherwise adam_step calls adam.step().
bool adam_step_fuses(torch::optim::Adam& adam);

/// adam.step(), computed in one pass where adam_step_fuses(adam) (the same values, bit for bit).
void adam_step(torch::optim::Adam& adam);

}  // namespace den
