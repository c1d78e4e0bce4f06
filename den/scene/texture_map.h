#pragma once
// Values stored per texel of a height x width texture and read back as a viewer samples a texture: bilinear filtering
// and glTF's REPEAT wrap. Texels without a value are filled first by the usual texture-baking dilation (each ring of
// empty texels next to filled ones takes the mean of its filled 4-neighbours), so that a lookup near a UV island's
// border reads the island's own values. den synth's material layout (den/synth/material_texture.h) and the blend
// weights of a fitted model (den relight, den export) are both stored this way.
#include <torch/torch.h>

namespace den {

class TextureMap {
 public:
  TextureMap() = default;
  /// `values` [n, K] (floating, finite) at the texels `texel` [n] (int64 row * width + col, distinct, in
  /// [0, height * width)). Texel (row, col) has its centre at uv = ((col + 0.5) / width, (row + 0.5) / height), as
  /// in den/scene/atlas.h. Empty texels within `padding` rings of the given ones are filled by dilation;
  /// padding < 0 fills every texel (ring by ring until none is empty: the whole texture is reachable through the
  /// wrap). Throws c10::Error naming the argument for a wrong shape, a texel out of range, or NaN / Inf.
  TextureMap(int64_t height, int64_t width, const torch::Tensor& texel, const torch::Tensor& values, int64_t padding);
  /// A square size x size texture.
  TextureMap(int64_t size, const torch::Tensor& texel, const torch::Tensor& values, int64_t padding)
      : TextureMap(size, size, texel, values, padding) {}

  /// The values at `uv` [k, 2] (any UVs; wrapped): [k, K] float64, the bilinear blend of the four texel centres
  /// around uv renormalised over the filled ones. `found`, if given, receives [k] bool: whether any of the four was
  /// filled (rows where none was are 0).
  torch::Tensor sample(const torch::Tensor& uv, torch::Tensor* found = nullptr) const;

  /// [H, W, K] float64: the given and the dilated values, 0 where still empty.
  torch::Tensor map() const;
  /// [H, W] bool: texels holding a value (given or dilated).
  torch::Tensor filled() const;
  /// Rings of dilation that were run.
  int64_t rings() const { return rings_; }

  int64_t height() const { return height_; }
  int64_t width() const { return width_; }
  int64_t channels() const { return values_.defined() ? values_.size(1) : 0; }
  bool defined() const { return values_.defined(); }

 private:
  int64_t height_ = 0, width_ = 0, rings_ = 0;
  torch::Tensor values_;  ///< [H * W, K] float64 (0 where empty)
  torch::Tensor filled_;  ///< [H * W] float64: 1 where values_ holds a value
};

}  // namespace den
