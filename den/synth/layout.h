#pragma once
// Where each material of a synthetic capture sits on the surface: Voronoi cells in UV space, a few per material,
// blended softly at their borders. The layout is a function of uv alone, so the ground-truth map (per texel
// centre) and the renderer (per ray hit) evaluate the same weights.
//
// Weights: for a point uv, let a be its nearest seed (its own cell) and b_k the nearest seed of material k.
// s_k = (|uv - b_k|^2 - |uv - a|^2) / (2 |b_k - a|) is the distance from uv to the bisector of a and b_k (the
// exact distance to the cell border where two cells meet; 0 for uv's own material). Then
//   w_k(uv) = exp(-s_k / tau) / sum_j exp(-s_j / tau),   tau = border_width / 4,
// so that across a border between two materials the weights follow logistic(2 x / tau) of the signed distance x:
// 0.5 / 0.5 on the border, 0.88 / 0.12 at border_width / 2 from it, > 0.999 at 2 border_width. w >= 0 and
// sum_k w_k = 1 everywhere; w is smooth across borders.
#include <torch/torch.h>

#include <cstdint>

namespace den {

struct LayoutOptions {
  LayoutOptions() = default;
  /// Number of materials K (>= 1).
  TORCH_ARG(int64_t, n_materials) = 1;
  /// Voronoi cells per material (>= 1): every material gets this many seeds.
  TORCH_ARG(int64_t, cells_per_material) = 3;
  /// Width of the blend at a border, in UV units (> 0): see the file comment.
  TORCH_ARG(double, border_width) = 0.015;
  /// Seeds the seed points and their assignment to materials.
  TORCH_ARG(uint64_t, seed) = 0;
  /// Candidate layouts tried (>= 1): the one whose least-covered material has the most area on `surface_uv`
  /// is kept.
  TORCH_ARG(int64_t, candidates) = 16;
};

class MaterialLayout {
 public:
  /// Seed points drawn from `surface_uv` [n, 2] (float32 or float64, the UVs of points on the surface, e.g. the
  /// atlas's covered texel centres, n >= 1), so every seed lies on the surface and every material owns at least
  /// the cell around its seeds. An empty surface_uv draws the seeds uniformly in [0, 1]^2.
  MaterialLayout(const LayoutOptions& options, const torch::Tensor& surface_uv);
  /// A layout with given seeds [n_cells, 2] float64 and their materials [n_cells] int64 in [0, K).
  MaterialLayout(torch::Tensor seeds, torch::Tensor cell_material, int64_t n_materials, double border_width);

  /// w(uv): uv [k, 2] (float32 or float64) -> [k, K] float64, >= 0, rows summing to 1. uv is first wrapped
  /// into [0, 1)^2 (uv - floor(uv), glTF's default REPEAT), so UVs outside the unit square read the tile.
  torch::Tensor weights(const torch::Tensor& uv) const;
  /// Fraction of `uv` [k, 2] whose largest weight is each material's: [K] float64.
  torch::Tensor area_fractions(const torch::Tensor& uv) const;

  int64_t n_materials() const { return n_materials_; }
  double border_width() const { return border_width_; }
  const torch::Tensor& seeds() const { return seeds_; }                  ///< [n_cells, 2] float64 uv
  const torch::Tensor& cell_material() const { return cell_material_; }  ///< [n_cells] int64

 private:
  torch::Tensor seeds_, cell_material_;
  int64_t n_materials_ = 1;
  double border_width_ = 0.015;
};

}  // namespace den
