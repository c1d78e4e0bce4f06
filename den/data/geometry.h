#pragma once
// From directions to the cosine tensor P of docs/design.md 2; shared by every loader and generator.
#include <torch/torch.h>

namespace den {

/// P [..., 4] = (i.n, o.n, h.n, i.h) with h = normalize(i + o), from unit normals n, directions to the light
/// wi and to the camera wo (all [..., 3], broadcastable, floating). Where i = -o the half vector is undefined;
/// it is taken as n there (the observation is back-lit and masked by any loader anyway).
torch::Tensor cosines_from_directions(const torch::Tensor& n, const torch::Tensor& wi, const torch::Tensor& wo);

/// Unit vectors [k, 3] from polar angle theta and azimuth phi (radians, [k]), z up.
torch::Tensor spherical_direction(const torch::Tensor& theta, const torch::Tensor& phi);

}  // namespace den
