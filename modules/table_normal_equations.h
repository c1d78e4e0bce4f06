#pragma once
// The table step of the alternating baseline (IO, train/baselines/io.h) as normal equations: with every point's
// z fixed and S and F held at the model's tables (Eq. 11), a rendering is linear in the entries of B*. Each
// valid observation reads, per basis c and channel, three entries: the two NDF samples it interpolates and k_d.
// Summed per NDF bin in float64 by the layers' kernel (modules/detail/basis_kernel.h), one evaluation of the
// geometry and Fresnel factor per observation, with no [p, m, n_c, C, 3] rows formed.
#include <den/data/observations.h>
#include <den/model/tabulated_svbrdf.h>

#include <torch/torch.h>

namespace den {

/// Adds the observations of the points [begin, end) of `obs` (valid ones: obs.mask) to the per-bin sums
///   Hb [n_s, C, 3 n_c, 3 n_c] += a a^T and gb [n_s, C, 3 n_c] += a I   (float64, contiguous),
/// grouped by the observation's NDF bin b = h.index. Row a of channel col is ordered (c, t), entry 3 c + t:
///   t = 0: z_c r W1_c (1 - w)   the NDF sample b
///   t = 1: z_c r W1_c w         the NDF sample b + 1 (w = h.weight, 0 at the last sample)
///   t = 2: z_c r / pi           k_d
/// with r the observation's radiance (V L (i.n) M) and W1_c the factor that multiplies basis c's interpolated
/// NDF value (the shadowing and Fresnel terms, S and F held). I^ = sum_{c, t} a B*_{c, t} for that channel.
/// z [n_p, n_c]; obs prepared with the model's options, read in the model's dtype. The sums are the same at any
/// thread count (the points are split into blocks fixed by end - begin, added in block order).
void add_table_normal_equations(const TabulatedSvbrdf& model, const PreparedObservations& obs, const torch::Tensor& z,
                                int64_t begin, int64_t end, torch::Tensor& Hb, torch::Tensor& gb);

}  // namespace den
