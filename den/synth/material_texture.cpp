#include <den/synth/material_texture.h>

namespace den {

MaterialTexture::MaterialTexture(const MaterialLayout& layout, const TextureAtlas& atlas, int64_t padding)
    : layout_(layout), size_(atlas.size) {
  TORCH_CHECK(padding >= 0, "MaterialTexture: padding expected >= 0, got ", padding);
  TORCH_CHECK(layout.dim() == 3, "MaterialTexture: expected a layout over world positions (D = 3), got D = ",
              layout.dim());
  map_ = TextureMap(size_, atlas.texel, layout.weights(atlas.position), padding);
  covered_ = torch::zeros({size_ * size_}, torch::kBool).index_fill_(0, atlas.texel.to(torch::kInt64), true).view({size_, size_});
}

torch::Tensor MaterialTexture::weights(const torch::Tensor& uv, const torch::Tensor& fallback) const {
  TORCH_CHECK(uv.dim() == 2 && uv.size(1) == 2, "MaterialTexture::weights: uv expected [k, 2], got ", uv.sizes());
  TORCH_CHECK(fallback.dim() == 2 && fallback.size(0) == uv.size(0) && fallback.size(1) == 3,
              "MaterialTexture::weights: fallback expected [", uv.size(0), ", 3], got ", fallback.sizes());
  torch::Tensor found;
  auto out = map_.sample(uv, &found);
  auto empty = (~found).nonzero().squeeze(1);
  if (empty.numel() > 0) out.index_copy_(0, empty, layout_.weights(fallback.index_select(0, empty)));
  return out;
}

torch::Tensor MaterialTexture::texel_weights() const {
  return (map_.map() * covered_.unsqueeze(2)).to(torch::kFloat32);
}

}  // namespace den
