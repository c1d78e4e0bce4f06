#include <den/scene/atlas_fill.h>

#include <ATen/Parallel.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

namespace den {
namespace {

/// Nearest-neighbour queries over fixed points through a uniform grid: the points are binned into cubic cells; a
/// query visits shells of cells at Chebyshev distance r = 0, 1, 2, ... around its own cell
/// and stops once the best point found is nearer than r cells (every point of a farther shell is at least r
/// cells away), so the answer is exact.
class PointGrid {
 public:
  PointGrid(const float* points, int64_t n) : p_(points), n_(n) {
    for (int a = 0; a < 3; ++a) lo_[a] = hi_[a] = p_[a];
    for (int64_t i = 0; i < n; ++i)
      for (int a = 0; a < 3; ++a) lo_[a] = std::min(lo_[a], p_[3 * i + a]), hi_[a] = std::max(hi_[a], p_[3 * i + a]);
    // Cells of the largest extent / 1024, doubled until the grid has no more cells than points: about one
    // point per occupied cell for points on a surface (texels), and no axis of more than 1024 cells.
    double extent = 1e-12;
    for (int a = 0; a < 3; ++a) extent = std::max(extent, static_cast<double>(hi_[a] - lo_[a]));
    cell_ = extent / 1024.0;
    for (;; cell_ *= 2) {
      double cells = 1;
      for (int a = 0; a < 3; ++a) {
        dims_[a] = std::max<int64_t>(1, static_cast<int64_t>((hi_[a] - lo_[a]) / cell_) + 1);
        cells *= static_cast<double>(dims_[a]);
      }
      if (cells <= std::max<double>(static_cast<double>(n), 1.0)) break;
    }
    start_.assign(static_cast<size_t>(dims_[0] * dims_[1] * dims_[2] + 1), 0);
    std::vector<int64_t> cell_of(static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) {
      cell_of[i] = cell_index(cell_coord(p_ + 3 * i));
      ++start_[static_cast<size_t>(cell_of[i] + 1)];
    }
    for (size_t c = 1; c < start_.size(); ++c) start_[c] += start_[c - 1];
    order_.resize(static_cast<size_t>(n));
    auto fill = start_;
    for (int64_t i = 0; i < n; ++i) order_[static_cast<size_t>(fill[static_cast<size_t>(cell_of[i])]++)] = i;
  }

  /// The nearest point to q for which `accept(i)` holds, or -1 if none does.
  template <typename Accept>
  int64_t nearest(const float* q, Accept accept) const {
    const auto c = cell_coord(q);
    int64_t best = -1;
    double best_d = std::numeric_limits<double>::infinity();
    auto visit = [&](int64_t i, int64_t j, int64_t k) {
      const int64_t cell = (i * dims_[1] + j) * dims_[2] + k;
      for (int64_t s = start_[static_cast<size_t>(cell)]; s < start_[static_cast<size_t>(cell + 1)]; ++s) {
        const int64_t p = order_[static_cast<size_t>(s)];
        double d = 0;
        for (int a = 0; a < 3; ++a) {
          const double e = static_cast<double>(p_[3 * p + a]) - q[a];
          d += e * e;
        }
        if (d < best_d && accept(p)) best_d = d, best = p;
      }
    };
    for (int64_t r = 0;; ++r) {
      // The shell of cells at Chebyshev distance r, clipped to the grid: whole rows where i or j is on the
      // shell, else only its two k faces.
      const int64_t i0 = std::max<int64_t>(0, c[0] - r), i1 = std::min(dims_[0] - 1, c[0] + r);
      const int64_t j0 = std::max<int64_t>(0, c[1] - r), j1 = std::min(dims_[1] - 1, c[1] + r);
      const int64_t k0 = std::max<int64_t>(0, c[2] - r), k1 = std::min(dims_[2] - 1, c[2] + r);
      for (int64_t i = i0; i <= i1; ++i)
        for (int64_t j = j0; j <= j1; ++j) {
          if (std::abs(i - c[0]) == r || std::abs(j - c[1]) == r) {
            for (int64_t k = k0; k <= k1; ++k) visit(i, j, k);
          } else {
            if (c[2] - r >= 0) visit(i, j, c[2] - r);
            if (r > 0 && c[2] + r < dims_[2]) visit(i, j, c[2] + r);
          }
        }
      // A point in shell r + 1 or beyond is at least r cells from q; past every border, nothing is left.
      if (best >= 0 && best_d <= (static_cast<double>(r) * cell_) * (static_cast<double>(r) * cell_)) break;
      bool inside = false;
      for (int a = 0; a < 3; ++a) inside = inside || c[a] - r > 0 || c[a] + r < dims_[a] - 1;
      if (!inside) break;
    }
    return best;
  }

 private:
  std::array<int64_t, 3> cell_coord(const float* x) const {
    std::array<int64_t, 3> c{};
    for (int a = 0; a < 3; ++a)
      c[a] = std::clamp<int64_t>(static_cast<int64_t>(std::floor((x[a] - lo_[a]) / cell_)), 0, dims_[a] - 1);
    return c;
  }
  int64_t cell_index(const std::array<int64_t, 3>& c) const { return (c[0] * dims_[1] + c[1]) * dims_[2] + c[2]; }

  const float* p_;
  int64_t n_;
  float lo_[3], hi_[3];
  double cell_ = 1;
  int64_t dims_[3] = {1, 1, 1};
  std::vector<int64_t> start_, order_;
};

}  // namespace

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
  auto missing = (~known).nonzero().squeeze(1).contiguous();
  if (missing.numel() == 0) return out;
  const auto kx = atlas.position.index_select(0, rows).to(torch::kFloat32).contiguous();
  const auto kn = atlas.normal.index_select(0, rows).to(torch::kFloat32).contiguous();
  const auto qx = atlas.position.index_select(0, missing).to(torch::kFloat32).contiguous();
  const auto qn = atlas.normal.index_select(0, missing).to(torch::kFloat32).contiguous();
  const PointGrid grid(kx.data_ptr<float>(), kx.size(0));
  auto best = torch::empty({missing.numel()}, torch::kInt64);
  const float *kn_p = kn.data_ptr<float>(), *qx_p = qx.data_ptr<float>(), *qn_p = qn.data_ptr<float>();
  int64_t* best_p = best.data_ptr<int64_t>();
  at::parallel_for(0, missing.numel(), 256, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      const float* n = qn_p + 3 * i;
      const auto same_side = [&](int64_t p) {
        return kn_p[3 * p] * n[0] + kn_p[3 * p + 1] * n[1] + kn_p[3 * p + 2] * n[2] > 0;
      };
      int64_t b = grid.nearest(qx_p + 3 * i, same_side);
      if (b < 0) b = grid.nearest(qx_p + 3 * i, [](int64_t) { return true; });
      best_p[i] = b;
    }
  });
  out.index_copy_(0, missing, values.index_select(0, best));
  return out;
}

}  // namespace den
