#include <den/scene/texture_map.h>
#include <den/util/tensor_options.h>

namespace den {
namespace {


/// Sum over the 4-neighbours (wrapping, as REPEAT does) of an [S, S, C] map.
torch::Tensor neighbour_sum(const torch::Tensor& map) {
  return torch::roll(map, {1}, {0}) + torch::roll(map, {-1}, {0}) + torch::roll(map, {1}, {1}) +
         torch::roll(map, {-1}, {1});
}

}  // namespace

TextureMap::TextureMap(int64_t height, int64_t width, const torch::Tensor& texel_in, const torch::Tensor& values_in,
                       int64_t padding)
    : height_(height), width_(width) {
  TORCH_CHECK(height >= 1 && height <= 32768 && width >= 1 && width <= 32768,
              "TextureMap: height and width expected in [1, 32768], got ", height, " x ", width);
  TORCH_CHECK(texel_in.dim() == 1, "TextureMap: texel expected [n], got ", texel_in.sizes());
  TORCH_CHECK(values_in.dim() == 2 && values_in.size(0) == texel_in.size(0) && values_in.size(1) >= 1,
              "TextureMap: values expected [", texel_in.size(0), ", K >= 1], got ", values_in.sizes());
  TORCH_CHECK(values_in.is_floating_point() && torch::isfinite(values_in).all().item<bool>(),
              "TextureMap: values must be finite floating-point numbers");
  const int64_t H = height, W = width, K = values_in.size(1);
  auto texel = texel_in.to(torch::kInt64);
  if (texel.numel() > 0)
    TORCH_CHECK(texel.min().item<int64_t>() >= 0 && texel.max().item<int64_t>() < H * W,
                "TextureMap: texel indices expected in [0, ", H * W, ")");
  auto map = torch::zeros({H * W, K}, kF64);
  map.index_copy_(0, texel, values_in.to(torch::kFloat64));
  auto filled = torch::zeros({H * W}, kF64);
  filled.index_fill_(0, texel, 1.0);
  TORCH_CHECK(filled.sum().item<double>() == static_cast<double>(texel.numel()), "TextureMap: texel indices must be distinct");
  auto m = map.view({H, W, K}), f = filled.view({H, W, 1});
  const int64_t max_rings = padding < 0 ? H + W : padding;  // every texel is within H + W rings
  for (int64_t ring = 0; ring < max_rings && texel.numel() > 0; ++ring) {
    auto count = neighbour_sum(f);
    auto grow = (f == 0) & (count > 0);
    if (!grow.any().item<bool>()) break;
    auto mean = neighbour_sum(m * f) / count.clamp_min(1.0);
    m = torch::where(grow, mean, m);
    f = torch::where(grow, torch::ones_like(f), f);
    ++rings_;
  }
  values_ = m.reshape({H * W, K}).contiguous();
  filled_ = f.reshape({H * W}).contiguous();
}

torch::Tensor TextureMap::sample(const torch::Tensor& uv_in, torch::Tensor* found) const {
  TORCH_CHECK(defined(), "TextureMap::sample: the map is empty");
  TORCH_CHECK(uv_in.dim() == 2 && uv_in.size(1) == 2, "TextureMap::sample: uv expected [k, 2], got ", uv_in.sizes());
  const int64_t H = height_, W = width_, K = channels();
  auto uv = uv_in.to(torch::kFloat64);
  // Texel centres sit at (i + 0.5) / W across and (i + 0.5) / H down; row 0 is v = 0, as in the atlas.
  auto x = uv.select(1, 0) * W - 0.5, y = uv.select(1, 1) * H - 0.5;
  auto x0 = torch::floor(x), y0 = torch::floor(y);
  auto fx = (x - x0).unsqueeze(1), fy = (y - y0).unsqueeze(1);
  auto xi = x0.to(torch::kInt64), yi = y0.to(torch::kInt64);
  auto sum = torch::zeros({uv.size(0), K}, kF64), norm = torch::zeros({uv.size(0), 1}, kF64);
  for (int dy = 0; dy <= 1; ++dy)
    for (int dx = 0; dx <= 1; ++dx) {
      auto index = torch::remainder(yi + dy, H) * W + torch::remainder(xi + dx, W);
      auto w = (dx ? fx : 1 - fx) * (dy ? fy : 1 - fy) * filled_.index_select(0, index).unsqueeze(1);
      sum += w * values_.index_select(0, index);
      norm += w;
    }
  if (found) *found = norm.squeeze(1) > 0;
  return sum / norm.clamp_min(1e-300);
}

torch::Tensor TextureMap::map() const { return values_.view({height_, width_, channels()}); }

torch::Tensor TextureMap::filled() const { return (filled_ > 0).view({height_, width_}); }

}  // namespace den
