#pragma once
// Synthetic captures with a known answer (DESIGN.md 2, 3, 8): a unit sphere of n_c blended basis BRDFs, imaged
// under one of two rigs, rendered with the project's own reference model (den::eval_bases / den::render), so
// that B_true and z_true reproduce I exactly before noise and quantisation. Used by the tests and as the
// built-in default capture of `den fit`.
//
// Rigs:
//  - Directional: DiLiGenT-like photometric stereo (DESIGN.md 8). Orthographic camera looking down -z, so
//    o = (0, 0, 1) for every point; a resolution x resolution normal map of the sphere (x right, y up, z towards
//    the camera, row 0 at the top), one point per pixel whose centre falls inside the disc; m directional lights
//    of irradiance `intensity`, laid out deterministically (a Fibonacci spiral of equal-area cells over the cap
//    within max_light_angle of the view axis). P = [n_p, m, 4] (i.n, o.n, h.n, i.h), h = normalize(i + o).
//  - Colocated: a point light on a pinhole camera (flash). n_points surface samples on a Fibonacci sphere;
//    m camera positions on a Fibonacci sphere of radius camera_distance (in sphere radii) around it; i = o per
//    point; irradiance L = I0 / r^2 with I0 = intensity * (camera_distance - 1)^2, so `intensity` is the
//    irradiance of the point nearest to the camera in both rigs. P = [n_p, m, 1] (i.n), brdf.colocated(true).
//
// Materials: basis c is the analytic normalised lobe (Beckmann or GGX, roughness alpha) tabulated at the n_s
// NDF samples and scaled by k_s (den::tabulate_ndf), white (the same table in every colour), plus the diffuse
// albedo k_d. The table is not renormalised: its quadrature k_s (den::specular_weights . table) differs from
// the material's k_s by the interpolant's error (see tests/test_synthetic.cpp for the measured bound).
#include <den/data/observations.h>

#include <array>
#include <cstdint>
#include <vector>

namespace den {

struct SyntheticMaterial {
  enum class Lobe { Beckmann, GGX };
  Lobe lobe = Lobe::Beckmann;
  double alpha = 0.3;  ///< roughness of the normalised lobe, > 0
  double k_s = 1.0;    ///< specular scale: integral of (h.n) D dw of the analytic scaled lobe, >= 0
  std::array<double, 3> k_d{{0.5, 0.5, 0.5}};  ///< diffuse albedo (RGB, each >= 0); grey captures use the mean
};

/// The default material set, extended deterministically to n_c >= 1 entries. The first three differ clearly:
/// shiny Beckmann (alpha 0.15) on dark red, medium GGX (alpha 0.3) on green, rough Beckmann (alpha 0.5) on
/// blue-white. Further entries alternate the lobe, cycle alpha over [0.1, 0.6] and hues around the colour wheel.
std::vector<SyntheticMaterial> default_synthetic_materials(int64_t n_c);

/// The NDF table of one material: [n_s] float64, k_s * lobe(theta_k) at the samples of DESIGN.md 3.
torch::Tensor tabulate_material(const SyntheticMaterial& material, int64_t n_s);

enum class SyntheticRig { Directional, Colocated };

/// How the bases are spread over the surface, as a function of the normal n (x right, y up, z to the camera):
///  - Regions: hard one-hot assignment by azimuth, n_c equal sectors of atan2(n_y, n_x) (pie slices of the
///    image in the directional rig, meridian wedges of the sphere in the co-located rig);
///  - Blend: z = softmax_c(blend_sharpness * n . d_c), d_c the unit direction at the centre of sector c in the
///    x-y plane: smooth, positive, summing to one, equal weights at the poles.
enum class SyntheticLayout { Regions, Blend };

struct SyntheticOptions {
  SyntheticOptions() = default;
  TORCH_ARG(SyntheticRig, rig) = SyntheticRig::Directional;
  /// Directional rig: the normal map is resolution x resolution pixels (>= 4).
  TORCH_ARG(int64_t, resolution) = 48;
  /// Co-located rig: number of surface samples (>= 1).
  TORCH_ARG(int64_t, n_points) = 1500;
  /// Number of images (lights, or camera positions), >= 1.
  TORCH_ARG(int64_t, m) = 40;
  /// Number of bases, 1 <= n_c <= materials.size() (or any n_c >= 1 with the default set).
  TORCH_ARG(int64_t, n_c) = 3;
  /// The materials of the bases; empty: default_synthetic_materials(n_c). Only the first n_c are used.
  TORCH_ARG(std::vector<SyntheticMaterial>, materials);
  TORCH_ARG(SyntheticLayout, layout) = SyntheticLayout::Regions;
  /// Blend layout: how quickly the weights change across the surface (>= 0; 0 gives equal weights everywhere).
  TORCH_ARG(double, blend_sharpness) = 4.0;
  /// Standard deviation of the additive Gaussian pixel noise (>= 0), applied before quantisation.
  TORCH_ARG(double, noise_sigma) = 0.0;
  /// 0: float pixels, no clipping; 8 or 16: clip to [0, 1] and round to k / (2^bits - 1), as a PNG stores them.
  TORCH_ARG(int64_t, bits) = 0;
  /// Seeds the noise (the geometry and layout are deterministic and do not depend on it).
  TORCH_ARG(uint64_t, seed) = 0;
  /// 3 (RGB) or 1 (grey: k_d is the mean of the material's RGB albedo).
  TORCH_ARG(int64_t, channels) = 3;
  /// float32 or float64: the dtype of every floating output tensor.
  TORCH_ARG(torch::ScalarType, dtype) = torch::kFloat32;
  /// Schlick F0 of every basis, in [0, 1].
  TORCH_ARG(double, f0) = 0.04;
  /// n_s, n_t, shadowing and fresnel are used as given; colocated is set from the rig (and fresnel is turned
  /// off for the co-located rig, where i.h = 1 makes F the constant F0: it is folded into the table instead).
  TORCH_ARG(BrdfOptions, brdf);
  /// Directional rig: largest angle between a light and the view axis, in degrees, in (0, 90).
  TORCH_ARG(double, max_light_angle) = 55.0;
  /// Co-located rig: distance of the cameras from the sphere's centre, in sphere radii, > 1.
  TORCH_ARG(double, camera_distance) = 3.0;
  /// Irradiance of the lights (directional), or at the point nearest the camera (co-located); > 0.
  TORCH_ARG(double, intensity) = 1.0;
};

struct SyntheticCapture {
  Observations obs;        ///< I, P, L [n_p, m, C] (L expanded, contiguous), M [n_p, m]; dtype of the options
  torch::Tensor B_true;    ///< [n_s + 1, n_c, C]: NDF rows (k_s * lobe, times F0 in the co-located rig when
                           ///< the requested brdf had fresnel on) and the k_d row
  torch::Tensor z_true;    ///< [n_p, n_c], >= 0, rows sum to 1
  torch::Tensor f0;        ///< [n_c], options.f0 (the co-located model ignores it: F0 is in B_true there)
  torch::Tensor normals;   ///< [n_p, 3] unit normals (= positions on the unit sphere), camera coordinates
  torch::Tensor pixel_index;  ///< [n_p] int64: row * width + col (directional); -1 (co-located: no image)
  int64_t height = 0;      ///< normal-map size of the directional rig; 0 for the co-located rig
  int64_t width = 0;
  /// [m, 3] unit vectors: directions to the lights (directional), or from the sphere's centre to the camera
  /// (co-located; the camera sits at camera_distance times this).
  torch::Tensor light_dirs;
  BrdfOptions brdf;        ///< the options the capture was rendered with (pass them to den::prepare)
  std::vector<SyntheticMaterial> materials;  ///< the n_c materials of the bases, in basis order
};

/// Render a synthetic capture. Ground truth: I = render(z_true, eval_bases(TabulatedSvbrdf(B_true, f0, brdf), terms(P, brdf),
/// true), L (i.n) M), then noise (masked values reset to 0), then quantisation. M is false where the point
/// does not see the light or the camera (i.n <= 0 or o.n <= 0); I = 0 there. Deterministic given the options.
SyntheticCapture make_synthetic_capture(const SyntheticOptions& options);

}  // namespace den
