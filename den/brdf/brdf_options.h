#pragma once
// Which terms of the reflectance model a scene needs (docs/design.md 6). A term that is off costs nothing: the
// observation terms it would need are not built and the kernels skip it.
#include <torch/torch.h>

namespace den {

struct BrdfOptions {
  BrdfOptions() = default;
  /// NDF samples per basis and colour (docs/design.md 2; 90 as in the paper).
  TORCH_ARG(int64_t, n_s) = 90;
  /// Nodes of the shadowing grid, uniform in cos(theta_k).
  TORCH_ARG(int64_t, n_t) = 64;
  /// Ashikhmin shadowing S(i) S(o); off: S = 1 (with cosines floored, see kMinCosine).
  TORCH_ARG(bool, shadowing) = true;
  /// Schlick Fresnel with a fixed F0 per basis; off: F = 1.
  TORCH_ARG(bool, fresnel) = true;
  /// Co-located capture (i = o): one cosine per observation, no half vector, one shadowing lookup, and no
  /// Fresnel (i.h = 1 makes F constant; F0 folds into the NDF's scale).
  TORCH_ARG(bool, colocated) = false;
};

/// Without shadowing the model divides by 4 (i.n)(o.n); cosines are floored at this value (about 89.94 degrees)
/// so grazing observations stay finite. The shadowed form needs no floor: it divides by Lambda instead.
constexpr double kMinCosine = 1e-3;

}  // namespace den
