#pragma once
// From den's tabulated bases to glTF's metallic-roughness material (for den export's glTF files).
//
// glTF 2.0 has one microfacet model: an isotropic GGX (Trowbridge-Reitz) NDF with roughness r (alpha = r^2) and
// F0 = mix(0.04, base colour, metallic). den's bases have a free tabulated NDF (docs/design.md 3), so each basis is
// summarised by its least-squares GGX lobe (fit_ggx, with its error stated), a metallic value (derive_metallic)
// and a base colour (derive_base_color); per point these are blended by the weights z (material_textures).
// What glTF cannot hold (the tables themselves) den keeps in the file's DEN_svbrdf extension (gltf_writer.h).
#include <torch/torch.h>

#include <cstdint>
#include <vector>

namespace den {

/// The isotropic GGX lobe closest to a tabulated NDF.
struct GgxFit {
  double alpha = 1.0;      ///< GGX alpha in [alpha_min, alpha_max]
  double roughness = 1.0;  ///< glTF roughness = sqrt(alpha)
  /// The given table's k_s = specular_weights(n_s) . D (the integral of (h.n) D dw_h, Eq. 3): the basis's
  /// specular scale whatever its shape.
  double scale = 0.0;
  /// a of the fitted table a * G(alpha) (G the normalised GGX NDF at the table's angles): the least-squares
  /// amplitude, equal to `scale` to the table's discretisation for a GGX table.
  double amplitude = 0.0;
  /// sqrt(sum_k q_k (D_k - a G_k)^2 / sum_k q_k D_k^2), q = specular_weights(n_s): the L2 error of the fitted
  /// table relative to the given one in the (h.n) dw_h measure of k_s. Measured (n_s = 90): < 3e-8 for GGX
  /// tables, 0.159 for Beckmann alpha 0.2 (fitted alpha 0.208), 0.101 for an even mix of GGX 0.05 and 0.5
  /// (fitted alpha 0.052). 0 (and alpha = alpha_max) for an all-zero table.
  double relative_error = 0.0;
};

struct GgxFitOptions {
  GgxFitOptions() = default;
  /// The search range of alpha (glTF roughness sqrt(alpha_min) .. sqrt(alpha_max)).
  TORCH_ARG(double, alpha_min) = 0.005;
  TORCH_ARG(double, alpha_max) = 1.0;
  /// Points of the dense grid, uniform in log alpha, before the golden-section refinement.
  TORCH_ARG(int64_t, grid) = 128;
  /// The refinement stops when the bracket in log alpha is this narrow.
  TORCH_ARG(double, tolerance) = 1e-7;
};

/// The normalised GGX NDF at the n_s table angles theta_k = (pi/2)(k / n_s)^2 for each alpha: [n_alpha, n_s]
/// float64 (alpha [n_alpha] float64, each > 0). Row i equals ggx_ndf(ndf_sample_angles(n_s), alpha[i]).
torch::Tensor ggx_tables(int64_t n_s, const torch::Tensor& alpha);

/// Fit a * G(alpha) to `ndf_table` ([n_s] samples of D, float32 or float64, finite, >= 0, n_s >= 2) by least
/// squares in the k_s measure: for each alpha, a is the weighted least-squares amplitude; alpha minimises the
/// relative error over a grid in log alpha, refined by golden section between the best point's neighbours.
/// The search is on [alpha_min, alpha_max]: a lobe sharper or flatter than that ends at the bound (and its error
/// says so). Throws c10::Error naming `ndf_table` for a wrong shape, NaN, Inf or negative samples.
GgxFit fit_ggx(const torch::Tensor& ndf_table, const GgxFitOptions& options = {});

/// The dielectric F0 of glTF's metallic-roughness model.
constexpr double kDielectricF0 = 0.04;

/// glTF metallic from a basis's diffuse albedo kd [C] and its specular reflectance at normal incidence
/// specular [C] (C = 1 or 3, float; for den's bases specular = k_s * F0 per colour, with F0 = 1 when Fresnel is
/// off). With s = mean(specular) and d = mean(kd):
///   metallic = clamp((s - 0.04) / (s - 0.04 + d), 0, 1),   and 0 when s <= 0.04,
/// the share of the reflectance above a dielectric's 0.04 that is specular rather than diffuse: 0 for a
/// dielectric (s = 0.04, any kd), 1 for a metal (kd = 0, s > 0.04), 0.5 when the excess specular equals kd.
/// Throws c10::Error for wrong shapes, NaN or Inf.
double derive_metallic(const torch::Tensor& kd, const torch::Tensor& specular);

/// glTF base colour [3] float32 in [0, 1] for that basis: mix(kd, specular, metallic), clamped; kd itself for a
/// dielectric (glTF's Lambert term is base colour / pi, as den's k_d / pi), the specular colour (glTF's F0) for a
/// metal. C = 1 is repeated to grey.
torch::Tensor derive_base_color(const torch::Tensor& kd, const torch::Tensor& specular, double metallic);

/// One basis of a fitted model as glTF sees it.
struct BasisMaterial {
  GgxFit fit;                ///< of the basis's NDF averaged over colours
  torch::Tensor kd;          ///< [3] float32 (grey repeated)
  torch::Tensor specular;    ///< [3] float32: k_s (q . D per colour) times the basis's F0
  double metallic = 0.0;     ///< derive_metallic(kd, specular)
  torch::Tensor base_color;  ///< [3] float32: derive_base_color(kd, specular, metallic)
};

/// The glTF view of each basis of B* [n_s + 1, n_c, C] (docs/design.md 2: NDF rows 0..n_s-1, k_d row n_s; C = 1 or 3;
/// float32 or float64) with Schlick F0 [n_c] (or one value; pass 1 for a model without Fresnel). Throws
/// c10::Error naming B or f0 for wrong shapes, NaN or Inf.
std::vector<BasisMaterial> basis_materials(const torch::Tensor& B, const torch::Tensor& f0,
                                           const GgxFitOptions& options = {});

/// The two glTF textures of a blended SVBRDF, linear float32 in [0, 1]:
struct MaterialTextures {
  torch::Tensor base_color;          ///< [H, W, 3]: sum_c z_c base_color_c (clamped to [0, 1])
  torch::Tensor metallic_roughness;  ///< [H, W, 3]: R = 0 (glTF's occlusion slot, unused), G = sum_c w_c
                                     ///< roughness_c, B = sum_c w_c metallic_c, w = z / sum_c z_c
};

/// Blend the bases by per-texel weights [H, W, n_c] (float, finite, >= 0; texels whose weights sum to 0, e.g.
/// uncovered ones, get the mean of the bases so the texture stays plausible under filtering). The base colour
/// takes the weights as given, so weights free in scale (den's refined ones may be) scale it; roughness and
/// metallic take them normalised to sum 1. Throws c10::Error naming `weights` for a wrong shape or n_c.
MaterialTextures material_textures(const std::vector<BasisMaterial>& bases, const torch::Tensor& weights);

}  // namespace den
