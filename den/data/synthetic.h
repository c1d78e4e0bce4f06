#pragma once
// Synthetic captures with a known answer (docs/design.md 2, 3, 8): a unit sphere of n_c blended basis BRDFs, imaged
// under one of two rigs, rendered with the project's own reference model (den::eval_bases / den::render), so
// that B_true and z_true reproduce I exactly before noise and quantisation. Used by the tests and as the
// built-in default capture of `den fit`.
//
// Rigs:
//  - Directional: DiLiGenT-like photometric stereo (docs/design.md 8). Orthographic camera looking down -z, so
//    o = (0, 0, 1) for every point; a resolution x resolution normal map of the sphere (x right, y up, z towards
//    the camera, row 0 at the top), one point per pixel whose centre falls inside the disc; m directional lights
//    of irradiance `intensity`, laid out deterministically (a Fibonacci spiral of equal-area cells over the cap
//    within max_light_angle of the view axis). P = [n_p, m, 4] (i.n, o.n, h.n, i.h), h = normalize(i + o).
//  - Colocated: a point light on a pinhole camera (flash). n_points surface samples on a Fibonacci sphere;
//    m camera positions on a Fibonacci sphere of radius camera_distance (in sphere radii) around it; i = o per
//    point; irradiance L = I0 / r^2 with I0 = intensity * (camera_distance - 1)^2, so `intensity` is the
//    irradiance of the point nearest to the camera in both rigs. P = [n_p, m, 1] (i.n), brdf.colocated(true).
//
// Materials (den::SynthMaterial, analytic): basis c is the normalised lobe (Beckmann or GGX, roughness alpha)
// tabulated at the n_s NDF samples and scaled by k_s (den::tabulate_ndf), per colour (grey captures: the mean of
// the three, or their common value), plus the diffuse albedo k_d, and the material's F0. The table is not
// renormalised: its quadrature k_s (den::specular_weights . table) differs from the material's k_s by the
// interpolant's error (see tests/test_synthetic.cpp for the measured bound).
#include <den/data/capture.h>

#include <array>
#include <cstdint>
#include <vector>

namespace den {

/// The default material set, extended deterministically to n_c >= 1 entries, every one with Schlick's `f0`: analytic
/// lobes (den/synth/materials.h) with a grey k_s. The first three differ clearly: shiny Beckmann (alpha 0.15) on
/// dark red, medium GGX (alpha 0.3) on green, rough Beckmann (alpha 0.5) on blue-white. Further entries alternate
/// the lobe, cycle alpha over [0.1, 0.6] and hues around the colour wheel.
std::vector<SynthMaterial> default_synthetic_materials(int64_t n_c, double f0 = 0.04);

/// An analytic material of the sphere's kind: the NDF `ndf` of roughness alpha, grey k_s, albedo k_d (RGB), F0;
/// named after its NDF ("beckmann" or "ggx"). Checked as den::SynthMaterial::analytic checks it.
SynthMaterial synthetic_material(AnalyticLobe::Ndf ndf, double alpha, double k_s, const std::array<double, 3>& k_d,
                                 double f0 = 0.04);

/// The NDF table of one analytic material: [n_s, 3] float64, k_s[ch] * lobe(theta_k) at the samples of
/// docs/design.md 3, per colour.
torch::Tensor tabulate_material(const SynthMaterial& material, int64_t n_s);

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
  /// The materials of the bases (analytic, den::SynthMaterial::analytic or synthetic_material); empty:
  /// default_synthetic_materials(n_c). Only the first n_c are used. Each basis's F0 is its material's.
  TORCH_ARG(std::vector<SynthMaterial>, materials);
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

/// Render a synthetic capture. Ground truth: I = render(z_true, eval_bases(TabulatedSvbrdf(B_true, F0, brdf),
/// terms(P, brdf)), L (i.n) M), F0 [n_c] the materials', then noise (masked values reset to 0), then
/// quantisation. M is false where the point does not see the light or the camera (i.n <= 0 or o.n <= 0); I = 0
/// there. Deterministic given the options.
///
/// The capture (den/data/capture.h), floating tensors in options.dtype():
///   obs          I, P, L [n_p, m, C] (L expanded, contiguous), M [n_p, m]; P [n_p, m, 4], or [n_p, m, 1]
///                co-located;
///   brdf         the options it was rendered with (pass them to den::prepare): options.brdf with colocated
///                set from the rig (and fresnel off under the co-located rig);
///   f0           the first material's F0, in options.dtype();
///   B_true       [n_s + 1, n_c, C]: NDF rows (k_s * lobe, times F0 in the co-located rig when the requested
///                brdf had fresnel on) and the k_d row; z_true [n_p, n_c]; materials [n_c];
///   normals      [n_p, 3] unit normals (= positions on the unit sphere), camera coordinates;
///   light_dirs   [m, 3] unit vectors: directions to the lights (directional), or from the sphere's centre to
///                the camera (co-located; the camera sits at camera_distance times this);
///   pixel_index  [n_p] int64: row * width + col (directional); -1 (co-located: no image);
///   height, width the normal-map size of the directional rig; 0 for the co-located rig.
/// name, source and image_names are the caller's to set.
Capture make_synthetic_capture(const SyntheticOptions& options);

}  // namespace den
