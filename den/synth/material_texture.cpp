#include <den/synth/material_texture.h>

namespace den {
namespace {

const auto kF64 = torch::TensorOptions().dtype(torch::kFloat64);

/// Sum over the 4-neighbours (wrapping, as REPEAT does) of an [S, S, C] map.
torch::Tensor neighbour_sum(const torch::Tensor& map) {
  return torch::roll(map, {1}, {0}) + torch::roll(map, {-1}, {0}) + torch::roll(map, {1}, {1}) +
         torch::roll(map, {-1}, {1});
}

}  // namespace

MaterialTexture::MaterialTexture(const MaterialLayout& layout, const TextureAtlas& atlas, int64_t padding)
    : layout_(layout), size_(atlas.size) {
  TORCH_CHECK(padding >= 0, "MaterialTexture: padding expected >= 0, got ", padding);
  TORCH_CHECK(layout.dim() == 3, "MaterialTexture: expected a layout over world positions (D = 3), got D = ",
              layout.dim());
  const int64_t S = size_, K = layout.n_materials();
  auto texel = atlas.texel.to(torch::kInt64);
  auto map = torch::zeros({S * S, K}, kF64);
  map.index_copy_(0, texel, layout.weights(atlas.position));
  auto filled = torch::zeros({S * S}, kF64);
  filled.index_fill_(0, texel, 1.0);
  covered_ = filled > 0;
  auto m = map.view({S, S, K}), f = filled.view({S, S, 1});
  for (int64_t ring = 0; ring < padding; ++ring) {
    auto count = neighbour_sum(f);
    auto grow = (f == 0) & (count > 0);
    auto mean = neighbour_sum(m * f) / count.clamp_min(1.0);
    m = torch::where(grow, mean, m);
    f = torch::where(grow, torch::ones_like(f), f);
  }
  padded_ = m.reshape({S * S, K}).contiguous();
  filled_ = f.reshape({S * S}).contiguous();
}

torch::Tensor MaterialTexture::weights(const torch::Tensor& uv_in, const torch::Tensor& fallback) const {
  TORCH_CHECK(uv_in.dim() == 2 && uv_in.size(1) == 2, "MaterialTexture::weights: uv expected [k, 2], got ",
              uv_in.sizes());
  TORCH_CHECK(fallback.dim() == 2 && fallback.size(0) == uv_in.size(0) && fallback.size(1) == 3,
              "MaterialTexture::weights: fallback expected [", uv_in.size(0), ", 3], got ", fallback.sizes());
  const int64_t S = size_, K = n_materials();
  auto uv = uv_in.to(torch::kFloat64);
  // Texel centres sit at (i + 0.5) / S; row 0 is v = 0, as in the atlas.
  auto x = uv.select(1, 0) * S - 0.5, y = uv.select(1, 1) * S - 0.5;
  auto x0 = torch::floor(x), y0 = torch::floor(y);
  auto fx = (x - x0).unsqueeze(1), fy = (y - y0).unsqueeze(1);
  auto xi = x0.to(torch::kInt64), yi = y0.to(torch::kInt64);
  auto sum = torch::zeros({uv.size(0), K}, kF64), norm = torch::zeros({uv.size(0), 1}, kF64);
  for (int dy = 0; dy <= 1; ++dy)
    for (int dx = 0; dx <= 1; ++dx) {
      auto index = torch::remainder(yi + dy, S) * S + torch::remainder(xi + dx, S);
      auto w = (dx ? fx : 1 - fx) * (dy ? fy : 1 - fy) * filled_.index_select(0, index).unsqueeze(1);
      sum += w * padded_.index_select(0, index);
      norm += w;
    }
  auto out = sum / norm.clamp_min(1e-300);
  auto empty = (norm.squeeze(1) <= 0).nonzero().squeeze(1);
  if (empty.numel() > 0) out.index_copy_(0, empty, layout_.weights(fallback.index_select(0, empty)));
  return out;
}

torch::Tensor MaterialTexture::texel_weights() const {
  const int64_t S = size_;
  return (padded_ * covered_.unsqueeze(1)).to(torch::kFloat32).view({S, S, n_materials()});
}

}  // namespace den
