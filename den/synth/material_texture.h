#pragma once
// A material layout baked into the mesh's texture, as an artist's SVBRDF texture is: the layout's weights at
// each covered texel's surface point (TextureAtlas::position: the texel's first triangle, so mirrored halves
// that share texels share their materials), padded past the islands' borders, and read back with bilinear
// filtering and glTF's REPEAT wrap, as a viewer samples a texture. den synth renders from it, and its stored map
// is the ground truth, so every ray hit's weights are the bilinear blend of ground-truth texels around its uv.
#include <den/scene/atlas.h>
#include <den/scene/texture_map.h>
#include <den/synth/layout.h>

#include <torch/torch.h>

namespace den {

class MaterialTexture {
 public:
  /// Bake `layout` (over world positions) at `atlas`'s texels. Uncovered texels within `padding` texels of the
  /// covered ones are filled by dilation (den/scene/texture_map.h), so that a bilinear lookup at an island's edge
  /// reads the island's values.
  MaterialTexture(const MaterialLayout& layout, const TextureAtlas& atlas, int64_t padding = 4);

  /// Weights at `uv` [k, 2] (any UVs; wrapped): [k, K] float64, rows summing to 1. Bilinear over the four texel
  /// centres around uv, renormalised over the filled ones; a uv none of whose four texels is filled (a sliver
  /// triangle far from every texel centre) reads the layout at `fallback` [k, 3], the hit's own position.
  torch::Tensor weights(const torch::Tensor& uv, const torch::Tensor& fallback) const;

  /// The covered texels' weights: [S, S, K] float32, 0 at uncovered texels (the ground-truth map).
  torch::Tensor texel_weights() const;

  int64_t size() const { return size_; }
  int64_t n_materials() const { return layout_.n_materials(); }
  const MaterialLayout& layout() const { return layout_; }

 private:
  MaterialLayout layout_;
  int64_t size_ = 0;
  TextureMap map_;         ///< the baked and dilated weights
  torch::Tensor covered_;  ///< [S, S] bool: texels of the atlas
};

}  // namespace den
