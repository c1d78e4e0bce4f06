#pragma once
// Where each material of a synthetic capture sits on the surface: Voronoi cells over the surface's points in
// space (den synth uses world positions), a few per material, blended softly at their borders. A layout in space
// is continuous across the UV atlas's seams, as a real object's paint is; den synth bakes it into the texture
// (den/synth/material_texture.h), and the renderer reads the texture, so the ground-truth map and the images agree.
//
// Weights: for a point x, let a be its nearest seed (its own cell) and b_k the nearest seed of material k.
// s_k = (|x - b_k|^2 - |x - a|^2) / (2 |b_k - a|) is the distance from x to the bisector of a and b_k (the
// exact distance to the cell border where two cells meet; 0 for x's own material). Then
//   w_k(x) = exp(-s_k / tau) / sum_j exp(-s_j / tau),   tau = border_width / 4,
// so that across a border between two materials the weights follow logistic(2 d / tau) of the signed distance d:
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
  /// Width of the blend at a border, in the points' units (> 0): see the file comment.
  TORCH_ARG(double, border_width) = 0.05;
  /// Seeds the seed points and their assignment to materials.
  TORCH_ARG(uint64_t, seed) = 0;
  /// Candidate layouts tried (>= 1): the one whose least-covered material has the most area on the surface
  /// is kept.
  TORCH_ARG(int64_t, candidates) = 16;
};

class MaterialLayout {
 public:
  /// Seed points drawn from `surface` [n, D] (float32 or float64, D >= 1: points of the surface, e.g. the atlas's
  /// texel positions, n >= n_materials * cells_per_material), so every seed lies on the surface and every
  /// material owns at least the cell around its seeds.
  MaterialLayout(const LayoutOptions& options, const torch::Tensor& surface);
  /// A layout with given seeds [n_cells, D] float64 and their materials [n_cells] int64 in [0, K).
  MaterialLayout(torch::Tensor seeds, torch::Tensor cell_material, int64_t n_materials, double border_width);

  /// w(x): points [k, D] (float32 or float64) -> [k, K] float64, >= 0, rows summing to 1.
  torch::Tensor weights(const torch::Tensor& points) const;
  /// Fraction of `points` [k, D] whose largest weight is each material's: [K] float64.
  torch::Tensor area_fractions(const torch::Tensor& points) const;

  int64_t n_materials() const { return n_materials_; }
  double border_width() const { return border_width_; }
  int64_t dim() const { return seeds_.size(1); }                         ///< D
  const torch::Tensor& seeds() const { return seeds_; }                  ///< [n_cells, D] float64
  const torch::Tensor& cell_material() const { return cell_material_; }  ///< [n_cells] int64

 private:
  torch::Tensor seeds_, cell_material_;
  int64_t n_materials_ = 1;
  double border_width_ = 0.05;
};

}  // namespace den
