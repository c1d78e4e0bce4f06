#pragma once
// A height field from a normal map, and its triangle mesh, so that shadow rays can be cast against the surface a
// single view sees. The camera is orthographic, looking down -z: camera x right, y up, z towards the camera;
// heights are in pixel units.
//
// Method: discrete least-squares (Poisson) integration of the gradient field over the 4-neighbour edges of the
// point set only (Quéau, Durou & Aujol 2018, "Normal Integration: A Survey", J. Math. Imaging Vis. 60, the
// section on the discrete least-squares functional). Each edge between two neighbouring points of the set asks
// the difference of their heights to equal the mean of the two points' slopes along it; no equation crosses the
// mask's border, so the border is a free (natural, Neumann) boundary and a mask of any shape (holes, several
// connected components) needs nothing special. The minimiser solves the normal equations L z = b with L the
// edge-weighted graph Laplacian of the point set: conjugate gradient, preconditioned by one V-cycle of an
// aggregation multigrid (each 2 x 2 block of a level's grid one node of the next, down to a single node; Galerkin
// coarse operators, red-black Gauss-Seidel smoothing, over-corrected coarse corrections), each connected
// component's free constant fixed by zero mean (the residual's per-component means are projected out).
// A depth discontinuity (an occluding boundary: the normals on either side cannot tell the step height) makes
// the gradient field inconsistent; the least-squares solution then spreads the error over the surfaces on both
// sides and bends them. As in the survey's non-quadratic (robust) variants, the edges are reweighted by the
// Cauchy weight of their residual, w = 1 / (1 + (r / s)^2), and the system re-solved (iteratively reweighted
// least squares, warm-started), so inconsistent edges lose their pull and the surfaces on either side stay as
// their normals say.
#include <den/scene/mesh.h>
#include <torch/torch.h>

#include <cstdint>

namespace den {

struct NormalIntegrationOptions {
  NormalIntegrationOptions() = default;
  /// Floor on n_z when forming the slopes -n_x / n_z and n_y / n_z: a normal nearly perpendicular to the view
  /// (an occluding contour) would give an unbounded slope; with the floor a unit normal's slope is at most
  /// 1 / min_nz (20 pixels of height per pixel for the default). In (0, 1].
  TORCH_ARG(double, min_nz) = 0.05;
  /// Robust (Cauchy) reweighting passes after the first, plain least-squares, solve; 0 = plain least squares.
  TORCH_ARG(int64_t, reweight_iterations) = 5;
  /// Residual scale s (pixels) of the Cauchy weight w = 1 / (1 + (r / s)^2). > 0.
  TORCH_ARG(double, cauchy_scale) = 1.0;
  /// Conjugate-gradient iterations per solve at most. > 0.
  TORCH_ARG(int64_t, max_cg_iterations) = 2000;
  /// Stop a solve once |b - L z| <= cg_tolerance |b| (relative residual). >= 0.
  TORCH_ARG(double, cg_tolerance) = 1e-8;
};

struct HeightField {
  int64_t height = 0, width = 0;  ///< image size H x W
  torch::Tensor pixel_index;      ///< [n_p] int64 row * width + col (row 0 at the top), as given
  torch::Tensor z;                ///< [n_p] float64 heights in pixel units (towards the camera); each connected
                                  ///< component (through the 4-neighbour edges) has mean 0
  /// [n_e] float64 final robust weight of each neighbour edge (1 everywhere for plain least squares): the edges
  /// are listed point by point in pixel_index order; for the point at (r, c), first its edge to (r, c + 1),
  /// then its edge to (r + 1, c), each if that pixel is in the set.
  torch::Tensor edge_weight;
  int64_t cg_iterations = 0;  ///< conjugate-gradient iterations used, over all solves
  double rms_residual = 0;    ///< RMS over the edges of (z_j - z_i - g_ij), pixels (unweighted)
};

/// The height field of `normals` [n_p, 3] (float32 or float64, camera space, n_z > 0: facing the camera; unit, or
/// scaled to unit length before use) at the pixels `pixel_index` [n_p] (int64, strictly increasing, row * width +
/// col in an image of height x width). Target differences: along a horizontal edge (r, c) -> (r, c + 1) the mean of the
/// two points' dz/dx = -n_x / n_z; along a vertical edge (r, c) -> (r + 1, c) (one row down, y decreasing by 1) the
/// mean of their dz/d(row) = +n_y / n_z. A point with no neighbour in the set is its own component and gets z = 0.
/// Throws c10::Error naming the argument: wrong shape or dtype, a pixel index out of range or not increasing, a
/// normal not finite or with n_z <= 0 (naming the first such point), options out of range. Warns if a solve
/// stops at max_cg_iterations.
HeightField integrate_normals(const torch::Tensor& normals, const torch::Tensor& pixel_index, int64_t height,
                              int64_t width, const NormalIntegrationOptions& options = {});

/// The height field as a mesh. Vertices at pixel centres: x = col + 0.5, y = -(row + 0.5), z = z (pixel units,
/// float32), normals = the given `normals` [n_p, 3] (float32), uvs = ((col + 0.5) / W, (row + 0.5) / H). Two
/// triangles for each 2 x 2 block of pixels all in the point set (split along the diagonal from its top-left to
/// its bottom-right pixel), one triangle for a block with exactly three; counter-clockwise seen from +z (the
/// camera). Vertex i is point i. Triangles are not cut at depth discontinuities: a step becomes a steep wall,
/// which is what a shadow ray should meet there. Throws c10::Error for a field whose tensors disagree in size
/// or a `normals` of the wrong shape.
TriangleMesh height_field_mesh(const HeightField& field, const torch::Tensor& normals);

}  // namespace den
