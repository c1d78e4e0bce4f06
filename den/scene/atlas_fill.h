#pragma once
// Values for the texels of a UV atlas that a fit left without one (texels too rarely observed to fit, den/scene/
// gather.h's min_observations): each takes the value of the nearest texel that has one, nearest on the surface
// in space, not in the texture. A UV-space dilation would carry values across chart borders, from surface far
// away; in space the nearest fitted point is the surface's own neighbourhood.
#include <den/scene/atlas.h>

namespace den {

/// The values of every texel of `atlas`: `values` [n, K] at `texel` [n] (int64, a subset of atlas.texel) are kept;
/// each other texel of the atlas takes the row of the nearest given texel in world position among those whose
/// shading normals face the same side (n . n' > 0, so the two sides of a thin shell do not mix; if none does, the
/// nearest of all). Returns [atlas.n_p(), K] in values' dtype, rows in atlas.texel's order. Throws c10::Error for
/// a texel not in the atlas or no value at all. Exact nearest neighbours through a uniform grid of the n points.
torch::Tensor fill_from_nearest_texels(const TextureAtlas& atlas, const torch::Tensor& texel, const torch::Tensor& values);

}  // namespace den
