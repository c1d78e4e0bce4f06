#pragma once
// The materials of a synthetic capture, for den synth's scenes and the built-in sphere (den/data/synthetic.h):
// either a measured RGL material (a `.bsdf` file, evaluated as measured through den::RglMaterial) or an analytic
// lobe, Lambertian diffuse plus a GGX (Trowbridge-Reitz) specular with Smith's height-correlated
// masking-shadowing G2 and Schlick's Fresnel:
//
//   f_r(i, o) = k_d / pi + k_s * D(h) * G2(i, o) * F(i.h) / (4 (i.n)(o.n)),
//   D(h)   = alpha^2 / (pi ((h.n)^2 (alpha^2 - 1) + 1)^2)           (den::ggx_ndf: integral of D (h.n) dw_h = 1),
//   G2     = 1 / (1 + Lambda(i) + Lambda(o)),  Lambda(w) = (sqrt(1 + alpha^2 tan^2 theta_w) - 1) / 2,
//   F(i.h) = F0 + (1 - F0) (1 - i.h)^5.
//
// Spec strings (SynthMaterial::parse):
//   - a path ending in `.bsdf`: an RGL measured material;
//   - a preset name (synth_preset_names()):
//       red-plastic   k_d 0.60/0.08/0.06, alpha 0.20, k_s 1, F0 0.04   glossy dielectric
//       blue-rubber   k_d 0.06/0.12/0.45, alpha 0.55, k_s 1, F0 0.04   rough dielectric
//       gold-metal    k_d 0.02/0.015/0.005, alpha 0.25, k_s 1.0/0.78/0.34, F0 0.9   coloured metal
//       white-matte   k_d 0.80/0.80/0.78, alpha 0.80, k_s 0.3, F0 0.04  nearly Lambertian
//       green-glossy  k_d 0.08/0.40/0.10, alpha 0.10, k_s 1, F0 0.04   sharp highlight
//       grey-satin    k_d 0.30/0.30/0.30, alpha 0.35, k_s 0.8, F0 0.04
//   - `ggx:alpha=A:kd=R/G/B:ks=S:f0=F`: an analytic lobe; every key is optional (defaults: AnalyticLobe()), in
//     any order; kd and ks take one value (grey) or three (R/G/B).
//
// The built-in sphere also uses analytic lobes with a Beckmann NDF (AnalyticLobe::Ndf::Beckmann, made by
// SynthMaterial::analytic, never parsed): it only tabulates their NDF (den/data/synthetic.h); eval refuses them.
#include <den/brdf/rgl_material.h>

#include <torch/torch.h>

#include <array>
#include <memory>
#include <string>
#include <vector>

namespace den {

/// Parameters of the analytic lobe (see the file comment).
struct AnalyticLobe {
  /// The normalised microfacet distribution: den::ggx_ndf (what spec strings give) or den::beckmann_ndf.
  enum class Ndf { GGX, Beckmann };
  double alpha = 0.25;                         ///< roughness of the NDF, in [0.01, 1]
  std::array<double, 3> k_d{{0.5, 0.5, 0.5}};  ///< diffuse albedo, RGB, each in [0, 1]
  std::array<double, 3> k_s{{1.0, 1.0, 1.0}};  ///< specular scale, RGB, each >= 0
  double f0 = 0.04;                            ///< Schlick reflectance at normal incidence, in [0, 1]
  Ndf ndf = Ndf::GGX;
};

class SynthMaterial {
 public:
  enum class Kind { Rgl, Analytic };

  /// Parse a spec (see the file comment). Throws c10::Error naming the spec and what was expected: an unknown
  /// preset (listing them), a bad key or number, a value out of range, or an unreadable `.bsdf`.
  static SynthMaterial parse(const std::string& spec);
  /// An analytic material with the given parameters (checked as parse checks them).
  static SynthMaterial analytic(const AnalyticLobe& lobe, const std::string& name, const std::string& spec);

  /// f_r(i, o), RGB, 1/sr (no cosine): wi (towards the light), wo (towards the camera) [k, 3] float64 unit
  /// vectors in the local frame (n = +z). Zero where either is at or below the horizon. Returns [k, 3] float64.
  /// Analytic: reciprocal (GGX lobes only: a Beckmann lobe throws c10::Error). RGL: RglMaterial::eval(wo, wi),
  /// the camera as the conditioning direction, as Mitsuba renders measured materials (the data are not exactly
  /// reciprocal; this order keeps f_r (i.n) bounded).
  torch::Tensor eval(const torch::Tensor& wi, const torch::Tensor& wo) const;

  /// The normalised microfacet distribution D(theta_h), 1/sr: theta_h [k] float64 radians -> [k] float64.
  /// Analytic: den::ggx_ndf(alpha) or den::beckmann_ndf(alpha); RGL: RglMaterial::ndf (the file's measured table).
  torch::Tensor ndf(const torch::Tensor& theta_h) const;

  Kind kind() const { return kind_; }
  const char* kind_name() const { return kind_ == Kind::Rgl ? "rgl" : "analytic"; }
  const std::string& name() const { return name_; }  ///< preset name, file stem, "ggx" or "beckmann"
  const std::string& spec() const { return spec_; }  ///< the string it was parsed from
  const AnalyticLobe& lobe() const { return lobe_; }  ///< analytic parameters (Kind::Analytic only)
  const RglMaterial& rgl() const;                    ///< the measured material (Kind::Rgl only)

 private:
  Kind kind_ = Kind::Analytic;
  std::string name_, spec_;
  AnalyticLobe lobe_;
  std::shared_ptr<const RglMaterial> rgl_;
};

/// The preset names parse accepts, in the order of the file comment.
std::vector<std::string> synth_preset_names();

/// The analytic specular term alone, without k_s and k_d: D G2 F / (4 (i.n)(o.n)) in the height-correlated
/// form 0.5 D F / ((o.n) sqrt((i.n)^2 (1 - a^2) + a^2) + (i.n) sqrt((o.n)^2 (1 - a^2) + a^2)), which stays finite
/// at grazing angles. wi, wo [k, 3] float64 local; returns [k] float64, 0 where either is below the horizon.
torch::Tensor ggx_specular(const torch::Tensor& wi, const torch::Tensor& wo, double alpha, double f0);

}  // namespace den
