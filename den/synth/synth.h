#pragma once
// den synth: a synthetic multi-view capture of a glTF mesh with known materials, written as a den capture folder
// (scene.json, den/scene/scene_description.h) plus its ground truth (den/synth/ground_truth.h).
//
// Pipeline: parse and check everything (options, materials, the mesh and its UVs) -> rasterise the UV atlas
// (texture_size^2) -> lay the materials out over the surface (den/synth/layout.h) and bake them into the texture
// (den/synth/material_texture.h) -> place the cameras and lights (den/synth/rig.h) -> render every view at unit
// light intensity (den/render/mesh_render.h, over den/synth/render.h's scene), reading the texture -> one
// intensity for all views, so that the brightest pixel of the whole capture is `peak` -> sensor noise -> write.
//
// Noise, on the linear value v in units of the sensor's full scale (1):
//   v' = clip(v + sqrt(v / full_well) N(0, 1) + read_noise N(0, 1), 0, 1)
// (shot noise in the Gaussian approximation of Poisson(v full_well) electrons, then read noise; the clip is the
// sensor's range: no negative counts, saturation at full scale). full_well = 0 turns shot noise off.
// Quantisation: PNG 16-bit (round to k / 65535); EXR float32 (exact) or half (about 3 significant digits).
//
// Output folder `out`:
//   images/view_000.exr, images/view_000.png, ...   the views (EXR channels R, G, B; PNG 16-bit RGB, linear)
//   scene.json                                      written last: it references the EXRs (or the PNGs)
//   ground_truth.json, ground_truth/...             see den/synth/ground_truth.h
// Every file is written atomically (a temporary, then a rename), and all input is checked before the first
// file is written: a bad option, material or mesh leaves `out` untouched.
#include <den/io/exr.h>
#include <den/synth/rig.h>

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace den {

struct SynthOptions {
  SynthOptions() = default;
  /// The mesh: .gltf or .glb with TEXCOORD_0 (required).
  TORCH_ARG(std::string, mesh);
  /// Material specs (den/synth/materials.h), K >= 1.
  TORCH_ARG(std::vector<std::string>, materials) = std::vector<std::string>{"red-plastic", "blue-rubber",
                                                                            "gold-metal"};
  TORCH_ARG(int64_t, views) = 64;
  TORCH_ARG(RigLights, lights) = RigLights::Colocated;
  TORCH_ARG(RigLayout, rig) = RigLayout::Sphere;
  /// Seeds the layout, the point lights' placement and the noise.
  TORCH_ARG(uint64_t, seed) = 0;
  TORCH_ARG(int64_t, image_size) = 512;    ///< pixels, square images, >= 8
  TORCH_ARG(int64_t, texture_size) = 512;  ///< ground-truth map size, in [8, 8192]
  /// Rays per pixel, a perfect square (den/render/mesh_render.h): 4 = a 2 x 2 stratified grid.
  TORCH_ARG(int64_t, samples_per_pixel) = 4;
  /// Camera and light distance from the bounding sphere's centre, in bounding radii (> 1).
  TORCH_ARG(double, distance) = 3.0;
  /// Point lights: angle between the light's and the camera's direction, degrees.
  TORCH_ARG(double, light_angle_deg) = 30.0;
  /// Layout (den/synth/layout.h): Voronoi cells per material over the surface, and the width of the soft blend
  /// at their borders in bounding radii (0.025: 4.4 texels of a 512^2 atlas on Suzanne, whose texels are
  /// 0.0057 radii across; 3.2 on DamagedHelmet's, 0.0078).
  TORCH_ARG(int64_t, cells_per_material) = 3;
  TORCH_ARG(double, border_width) = 0.025;
  /// The brightest noiseless pixel of the capture, in (0, 1]: sets the one light intensity of all views.
  TORCH_ARG(double, peak) = 0.9;
  /// Electrons at full scale (value 1), >= 0; 0: no shot noise.
  TORCH_ARG(double, full_well) = 20000.0;
  /// Read-noise standard deviation, in units of full scale, >= 0.
  TORCH_ARG(double, read_noise) = 0.0005;
  /// Storage of the EXR images.
  TORCH_ARG(ExrPixelType, exr_pixel_type) = ExrPixelType::Float;
  /// scene.json references the PNGs instead of the EXRs.
  TORCH_ARG(bool, scene_png) = false;
  /// Output folder (required; created if missing).
  TORCH_ARG(std::string, out);
};

struct SynthResult {
  std::string out;           ///< the output folder
  std::string scene;         ///< path of scene.json
  std::string ground_truth;  ///< path of ground_truth.json
  int64_t views = 0;
  double intensity = 0;      ///< the lights' intensity (per steradian, the same in R, G, B and in every view)
  double render_seconds = 0, total_seconds = 0;
  /// A summary for printing: the fields above, the material areas, the atlas and the timings.
  nlohmann::json summary;
};

/// Check `options` and render and write the capture (see the file comment). Throws c10::Error naming the field,
/// spec or file on bad input, before anything is written.
SynthResult synthesise(const SynthOptions& options);

}  // namespace den
