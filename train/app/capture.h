#pragma once
// A capture as den fit and den eval see it: observations from any loader (the built-in synthetic sphere or a
// DiLiGenT folder), with what the outputs need to map points back to an image, and the split into training
// and held-out images.
#include <den/data/observations.h>
#include <den/scene/normal_map_shadows.h>

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace den {

struct Capture {
  std::string name;              ///< "synthetic" or the DiLiGenT object's name
  std::string source;            ///< the folder, or "built-in synthetic"
  Observations obs;
  BrdfOptions brdf;
  double f0 = 0.04;              ///< Schlick F0 the model should use
  int64_t height = 0, width = 0; ///< image size (0: no image space)
  torch::Tensor pixel_index;     ///< [n_p] row * width + col, or undefined
  std::vector<std::string> image_names;
  torch::Tensor B_true, z_true;  ///< the known answer (synthetic only)
  int bit_depth = 0;             ///< 8 or 16 for quantised captures, 0 for float
  /// The geometry P was computed from (directional rigs, orthographic view o = (0, 0, 1)): [n_p, 3] unit
  /// normals and [m, 3] unit directions to the lights; undefined for a co-located capture.
  torch::Tensor normals, light_dirs;
  torch::Tensor saturated;       ///< [n_p, m] bool: observations masked as saturated (undefined: none)
  /// Texture-space captures (scene.json): height = width = the atlas size and pixel_index the texel; `report`
  /// says what gathering found (covered, dropped and overlapping texels, rays, seconds).
  nlohmann::json report;
  /// den synth's ground truth, when the scene names one: the true material weights of each point [n_p, K]
  /// (float64), each material's NDF [K, n_theta] (normalised, integral D cos = 1) at ndf_theta [n_theta] radians.
  torch::Tensor material_weights, material_ndfs, ndf_theta;
  std::vector<std::string> material_names;
  /// Each material as den/synth/materials.h parses it (an analytic spec, or the absolute `.bsdf` path).
  std::vector<std::string> material_specs;
};

struct CaptureOptions {
  CaptureOptions() = default;
  /// Leading images to drop (DiLiGenT's bear: 20).
  TORCH_ARG(int64_t, drop_first) = 0;
  TORCH_ARG(BrdfOptions, brdf) = BrdfOptions();
  TORCH_ARG(uint64_t, seed) = 0;
  /// scene.json captures: atlas size (den/scene/gather.h).
  TORCH_ARG(int64_t, texture_size) = 512;
  /// Cast shadows: scene.json captures trace the mesh (den/scene/gather.h); DiLiGenT folders the height field of
  /// their normals (den/scene/normal_map_shadows.h). The built-in sphere is convex and has none.
  TORCH_ARG(bool, visibility) = true;
  /// How DiLiGenT folders' shadows are cast.
  TORCH_ARG(CastShadowOptions, shadows) = CastShadowOptions();
};

/// `data` empty (or "builtin"): the built-in synthetic capture (seeded); "builtin:colocated": the same
/// materials under a co-located (flash) rig; a path ending in .json: a scene.json capture of a mesh, gathered in
/// texture space (train/app/scene_capture.h); otherwise a DiLiGenT folder.
Capture load_capture(const std::string& data, const CaptureOptions& options);

/// Whether load_capture reads `data` as a scene.json capture of a mesh (a path ending in .json).
bool is_scene_capture(const std::string& data);

/// The capture with every normal's polar angle (from the view axis) perturbed by uniform noise in
/// [-amplitude, amplitude] degrees (clamped to [0, 89.9] degrees; azimuth kept), seeded, and P and M recomputed
/// from the perturbed normals as a user holding those normals would (M: i.n and o.n above the loaders' floor,
/// not saturated). The paper's normal-noise experiment (Sec. 5.5). Needs normals and light_dirs.
Capture perturb_normals(const Capture& capture, double amplitude_deg, uint64_t seed);

/// A co-located capture (P [n_p, m, 1]) as a general one: P [n_p, m, 4] = (i.n, i.n, i.n, 1) and
/// brdf.colocated(false), so the model evaluates every term the co-located simplification drops. The trade
/// table measures what the simplification saves on the same data.
Capture expand_colocated(const Capture& capture);

/// The capture's observations in another floating dtype (float32 or float64).
Capture with_dtype(const Capture& capture, torch::ScalarType dtype);

/// How held_out_images spreads the held-out images over a capture.
///  - "rotated" (the default): in each run of `stride` consecutive images (a row of a light grid) one image is
///    held out, and its column rotates from row to row: j is held out when (j + j / stride) % stride ==
///    stride - 1. DiLiGenT's 96 lights are a 12 x 8 grid stored row by row, so every column is held out once
///    or twice, instead of always the grid's last column.
///  - "stride": every stride-th image, j % stride == stride - 1 (den before 2026-12-16; kept to compare).
/// Throws c10::Error for another name.
bool rotated_split(const std::string& split);

/// The held-out images of a capture of m images: one in every `stride` (0: none), spread as `split` says.
std::vector<int64_t> held_out_images(int64_t m, int64_t stride, const std::string& split = "rotated");

/// The observations of the images in `images` (0-based, along dim 1).
Observations select_images(const Observations& obs, const std::vector<int64_t>& images);

/// The complement of `images` in [0, m).
std::vector<int64_t> other_images(int64_t m, const std::vector<int64_t>& images);

}  // namespace den
