#pragma once
// The ground truth of a synthetic capture (den synth): which material sits where, and what each material is.
//
// Files, relative to the capture's folder:
//   ground_truth.json                   {"format": "den-ground-truth", "version": 1, "texture_size": S,
//                                        "material_map": "ground_truth/material_weights.exr",
//                                        "coverage_map": "ground_truth/coverage.png",
//                                        "materials": [{"name", "spec", "kind": "rgl" | "analytic",
//                                                       "ndf": {"theta_h": [90 radians], "D": [90, 1/sr]},
//                                                       "ndf_integral", and "params" (analytic: alpha, kd, ks,
//                                                       f0) or "file", "description" (rgl)}],
//                                        "layout": {...}, "atlas": {...}, "noise": {...}, "rig": {...}}
//   ground_truth/material_weights.exr   S x S, float32 channels m0..m{K-1}: the material texture's weights at
//                                        covered texels (the layout at the texel's surface point,
//                                        den/synth/material_texture.h), 0 at texels the atlas does not cover
//                                        (row 0 is v = 0, as in glTF); den synth's renderer reads this texture
//   ground_truth/coverage.png           S x S, 8-bit grey: 1 where the atlas covers the texel, else 0
// The NDF is sampled at theta_h = (pi/2) u^2, u = k / 89, k = 0..89 (both ends included) and divided by its
// hemispherical integral of D(h) (h.n) dw_h (ndf_integral, by quadrature of the material's own D), so that the
// stored D integrates to 1.
#include <den/scene/atlas.h>
#include <den/synth/material_texture.h>
#include <den/synth/materials.h>

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace den {

/// Number of NDF samples in ground_truth.json.
constexpr int64_t kGroundTruthNdfSamples = 90;

/// theta_h of the stored NDF samples: [90] float64, (pi/2) (k / 89)^2.
torch::Tensor ground_truth_ndf_angles();

/// Integral over the hemisphere of D(h) (h.n) dw_h for `material`'s ndf, by the midpoint rule on 4096 cells of
/// u = sqrt(theta_h / (pi/2)) (fine near theta_h = 0, where sharp lobes peak). Returns the integral (~1).
double ndf_hemisphere_integral(const SynthMaterial& material);

/// The JSON entry of one material (see the file comment).
nlohmann::json material_ground_truth(const SynthMaterial& material);

/// Write ground_truth.json and the ground_truth/ maps (texture.texel_weights(), the atlas's coverage) under
/// `folder` (which must exist), each file atomically. `extra` is merged into the JSON's top level (the capture's
/// layout, atlas, noise and rig records). Returns the JSON's path relative to folder ("ground_truth.json").
std::string write_ground_truth(const std::string& folder, const std::vector<SynthMaterial>& materials,
                               const MaterialTexture& texture, const TextureAtlas& atlas, const nlohmann::json& extra);

/// Write `value` as pretty-printed JSON at `path`, atomically (den/io/files.h's temporary and rename).
void write_json_file(const std::string& path, const nlohmann::json& value);

}  // namespace den
