#include <den/synth/layout.h>
#include <den/util/tensor_options.h>

#include <ATen/CPUGeneratorImpl.h>

#include <limits>

namespace den {
namespace {

// Area fractions of a candidate layout are judged on at most this many surface points (a fixed, evenly strided
// subset): enough for a fraction to about 1 %, and cheap enough to try 16 candidates on a 512^2 atlas.
constexpr int64_t kAreaSamples = 20000;

// One candidate: n_cells distinct surface points as seeds, and a shuffled assignment in which every material gets
// cells_per_material cells.
std::pair<torch::Tensor, torch::Tensor> draw_candidate(const LayoutOptions& o, const torch::Tensor& surface,
                                                      uint64_t stream) {
  auto gen = at::detail::createCPUGenerator(o.seed() * 0x9E3779B97F4A7C15ull + stream);
  const int64_t n_cells = o.n_materials() * o.cells_per_material();
  auto pick = torch::randperm(surface.size(0), gen, torch::TensorOptions().dtype(torch::kInt64));
  auto seeds = surface.index_select(0, pick.slice(0, 0, n_cells));
  auto material = torch::remainder(torch::randperm(n_cells, gen, torch::TensorOptions().dtype(torch::kInt64)),
                                   o.n_materials());
  return {seeds, material};
}

// The points a candidate's areas are judged on: the surface's points, strided down to kAreaSamples.
torch::Tensor area_points(const torch::Tensor& surface) {
  const int64_t stride = std::max<int64_t>(1, surface.size(0) / kAreaSamples);
  return surface.slice(0, 0, surface.size(0), stride);
}

}  // namespace

MaterialLayout::MaterialLayout(torch::Tensor seeds, torch::Tensor cell_material, int64_t n_materials,
                               double border_width)
    : seeds_(seeds.to(torch::kFloat64).contiguous()),
      cell_material_(cell_material.to(torch::kInt64).contiguous()),
      n_materials_(n_materials),
      border_width_(border_width) {
  TORCH_CHECK(n_materials >= 1, "MaterialLayout: n_materials expected >= 1, got ", n_materials);
  TORCH_CHECK(border_width > 0.0 && std::isfinite(border_width),
              "MaterialLayout: border_width expected > 0, got ", border_width);
  TORCH_CHECK(seeds_.dim() == 2 && seeds_.size(1) >= 1 && seeds_.size(0) >= 1,
              "MaterialLayout: seeds expected [n_cells >= 1, D >= 1], got ", seeds_.sizes());
  TORCH_CHECK(cell_material_.dim() == 1 && cell_material_.size(0) == seeds_.size(0),
              "MaterialLayout: cell_material expected [", seeds_.size(0), "], got ", cell_material_.sizes());
  TORCH_CHECK(cell_material_.min().item<int64_t>() >= 0 && cell_material_.max().item<int64_t>() < n_materials,
              "MaterialLayout: cell_material expected values in [0, ", n_materials, ")");
  for (int64_t k = 0; k < n_materials; ++k)
    TORCH_CHECK((cell_material_ == k).any().item<bool>(), "MaterialLayout: material ", k, " has no cell");
}

MaterialLayout::MaterialLayout(const LayoutOptions& o, const torch::Tensor& surface_points) {
  TORCH_CHECK(o.n_materials() >= 1, "LayoutOptions: n_materials expected >= 1, got ", o.n_materials());
  TORCH_CHECK(o.cells_per_material() >= 1, "LayoutOptions: cells_per_material expected >= 1, got ",
              o.cells_per_material());
  TORCH_CHECK(o.candidates() >= 1, "LayoutOptions: candidates expected >= 1, got ", o.candidates());
  TORCH_CHECK(surface_points.dim() == 2 && surface_points.size(1) >= 1,
              "MaterialLayout: surface points expected [n, D], got ", surface_points.sizes());
  const int64_t n_cells = o.n_materials() * o.cells_per_material();
  TORCH_CHECK(surface_points.size(0) >= n_cells, "MaterialLayout: ", n_cells,
              " cells need at least as many surface points, got ", surface_points.size(0),
              " (use a larger texture_size)");
  auto surface = surface_points.to(torch::kFloat64);
  auto judge = area_points(surface);
  double best = -1.0;
  for (int64_t c = 0; c < o.candidates(); ++c) {
    auto [seeds, material] = draw_candidate(o, surface, static_cast<uint64_t>(c));
    MaterialLayout candidate(seeds, material, o.n_materials(), o.border_width());
    const double least = candidate.area_fractions(judge).min().item<double>();
    if (least > best) {
      best = least;
      *this = candidate;
    }
  }
}

torch::Tensor MaterialLayout::weights(const torch::Tensor& points) const {
  TORCH_CHECK(points.dim() == 2 && points.size(1) == dim(), "MaterialLayout::weights: points expected [k, ", dim(),
              "], got ", points.sizes());
  auto x = points.to(torch::kFloat64);
  const int64_t k = x.size(0);
  if (k == 0) return torch::zeros({0, n_materials_}, kF64);
  auto d2 = (x.unsqueeze(1) - seeds_.unsqueeze(0)).pow(2).sum(2);  // [k, n_cells]
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<torch::Tensor> nearest_d2, nearest_cell;
  for (int64_t m = 0; m < n_materials_; ++m) {
    auto [d, i] = d2.masked_fill((cell_material_ != m).unsqueeze(0), inf).min(1);
    nearest_d2.push_back(d);
    nearest_cell.push_back(i);
  }
  auto dk = torch::stack(nearest_d2, 1);    // [k, K]
  auto ck = torch::stack(nearest_cell, 1);  // [k, K]
  auto own = dk.argmin(1, true);            // [k, 1] the point's own material
  auto d_own = dk.gather(1, own);
  auto seed_own = seeds_.index_select(0, ck.gather(1, own).squeeze(1)).unsqueeze(1);  // [k, 1, 2]
  auto seed_k = seeds_.index_select(0, ck.reshape(-1)).reshape({k, n_materials_, dim()});
  auto gap = (seed_k - seed_own).norm(2, 2);
  // gap is 0 only for the point's own material (same seed; its numerator is 0 too) or for two seeds on the same point,
  // which the constructors' distinct surface points avoid; the floor keeps 0 / 0 out of the own material's s.
  auto s = (dk - d_own) / (2.0 * gap.clamp_min(1e-12));
  const double tau = border_width_ / 4.0;
  return torch::softmax(-s / tau, 1);
}

torch::Tensor MaterialLayout::area_fractions(const torch::Tensor& points) const {
  auto w = weights(points);
  if (w.size(0) == 0) return torch::zeros({n_materials_}, kF64);
  auto owner = w.argmax(1);
  return torch::bincount(owner, {}, n_materials_).to(torch::kFloat64) / static_cast<double>(w.size(0));
}

}  // namespace den
