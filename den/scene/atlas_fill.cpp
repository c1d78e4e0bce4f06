#include <den/scene/atlas_fill.h>

#include <limits>

namespace den {

torch::Tensor fill_from_nearest_texels(const TextureAtlas& atlas, const torch::Tensor& texel_in, const torch::Tensor& values) {
  TORCH_CHECK(texel_in.dim() == 1 && values.dim() == 2 && values.size(0) == texel_in.size(0),
              "fill_from_nearest_texels: expected texel [n] and values [n, K], got ", texel_in.sizes(), " and ",
              values.sizes());
  TORCH_CHECK(texel_in.numel() > 0, "fill_from_nearest_texels: no texel has a value");
  const int64_t S = atlas.size;
  // Row of each atlas texel, by texel index.
  auto row_of = torch::full({S * S}, -1, torch::kInt64);
  row_of.index_put_({atlas.texel}, torch::arange(atlas.n_p(), torch::kInt64));
  auto texel = texel_in.to(torch::kInt64);
  TORCH_CHECK(texel.min().item<int64_t>() >= 0 && texel.max().item<int64_t>() < S * S,
              "fill_from_nearest_texels: texel index out of the ", S, " x ", S, " atlas");
  auto rows = row_of.index_select(0, texel);
  TORCH_CHECK((rows >= 0).all().item<bool>(), "fill_from_nearest_texels: a texel with a value is not in the atlas");
  auto out = torch::zeros({atlas.n_p(), values.size(1)}, values.options());
  out.index_copy_(0, rows, values);
  auto known = torch::zeros({atlas.n_p()}, torch::kBool).index_fill_(0, rows, true);
  auto missing = (~known).nonzero().squeeze(1);
  if (missing.numel() == 0) return out;
  auto kx = atlas.position.index_select(0, rows), kn = atlas.normal.index_select(0, rows);
  constexpr int64_t kBlock = 128;  // 128 x n distances at a time (n = 150k: 77 MB)
  for (int64_t s = 0; s < missing.numel(); s += kBlock) {
    auto q = missing.slice(0, s, std::min(missing.numel(), s + kBlock));
    auto d2 = torch::cdist(atlas.position.index_select(0, q), kx).square();                // [b, n]
    auto same_side = torch::matmul(atlas.normal.index_select(0, q), kn.t()) > 0;           // [b, n]
    auto masked = torch::where(same_side, d2, torch::full_like(d2, std::numeric_limits<float>::infinity()));
    auto best = std::get<1>(masked.min(1));
    auto fallback = std::get<1>(d2.min(1));
    auto any = same_side.any(1);
    best = torch::where(any, best, fallback);
    out.index_copy_(0, q, values.index_select(0, best));
  }
  return out;
}

}  // namespace den
