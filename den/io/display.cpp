#include <den/io/display.h>

#include <algorithm>
#include <cmath>

namespace den {

torch::Tensor linear_to_srgb(const torch::Tensor& linear) {
  auto v = linear.clamp(0.0, 1.0);
  return torch::where(v <= 0.0031308, v * 12.92, 1.055 * torch::pow(v, 1.0 / 2.4) - 0.055);
}

torch::Tensor srgb_to_linear(const torch::Tensor& encoded) {
  return torch::where(encoded <= 0.04045, encoded / 12.92, torch::pow((encoded + 0.055) / 1.055, 2.4));
}

double display_exposure(const std::vector<torch::Tensor>& linear) {
  std::vector<torch::Tensor> bright;
  for (const auto& image : linear) {
    TORCH_CHECK(image.dim() >= 2, "display_exposure: expected [..., C] images, got ", image.sizes());
    auto b = std::get<0>(image.to(torch::kFloat64).reshape({-1, image.size(-1)}).max(1));
    bright.push_back(b.masked_select(b > 0));
  }
  auto all = bright.empty() ? torch::empty({0}, torch::kFloat64) : torch::cat(bright);
  if (all.numel() == 0) return 1.0;
  const double p = torch::quantile(all, kDisplayPercentile / 100.0).item<double>();
  return p > 0 && std::isfinite(p) ? 1.0 / p : 1.0;
}

torch::Tensor to_display(const torch::Tensor& linear, double exposure) {
  TORCH_CHECK(exposure > 0 && std::isfinite(exposure), "to_display: exposure must be positive, got ", exposure);
  return linear_to_srgb(linear.to(torch::kFloat32) * static_cast<float>(exposure)).contiguous();
}

torch::Tensor contact_sheet(const std::vector<std::vector<torch::Tensor>>& rows, int64_t gap, double background) {
  TORCH_CHECK(!rows.empty() && !rows.front().empty(), "contact_sheet: expected at least one tile");
  TORCH_CHECK(gap >= 0, "contact_sheet: gap must be >= 0, got ", gap);
  const auto& first = rows.front().front();
  TORCH_CHECK(first.dim() == 3, "contact_sheet: tiles must be [H, W, C], got ", first.sizes());
  const int64_t H = first.size(0), W = first.size(1), C = first.size(2);
  const int64_t n_rows = static_cast<int64_t>(rows.size()), n_cols = static_cast<int64_t>(rows.front().size());
  auto sheet = torch::full({n_rows * (H + gap) + gap, n_cols * (W + gap) + gap, C}, background, torch::kFloat32);
  for (int64_t r = 0; r < n_rows; ++r) {
    TORCH_CHECK(static_cast<int64_t>(rows[r].size()) == n_cols, "contact_sheet: row ", r, " has ", rows[r].size(),
                " tiles, row 0 has ", n_cols);
    for (int64_t c = 0; c < n_cols; ++c) {
      const auto& tile = rows[r][c];
      TORCH_CHECK(tile.sizes() == first.sizes(), "contact_sheet: tile (", r, ", ", c, ") is ", tile.sizes(),
                  ", tile (0, 0) is ", first.sizes());
      const int64_t y = gap + r * (H + gap), x = gap + c * (W + gap);
      sheet.slice(0, y, y + H).slice(1, x, x + W).copy_(tile);
    }
  }
  return sheet;
}

}  // namespace den
