#pragma once
// The factor from reflectance to pixel (docs/design.md 9: I^ = V rho L (i.n)), the one formula prepare() and every
// caller that needs it under other visibility use.
#include <den/data/observations.h>

namespace den {

/// [n_p, m, C] in I's dtype: V L (i.n) M with i.n clamped to [0, 1] and L broadcast to I's shape; without V
/// (every light reaching every point) when `visibility` is false or V is undefined.
torch::Tensor radiance(const Observations& obs, bool visibility = true);

}  // namespace den
