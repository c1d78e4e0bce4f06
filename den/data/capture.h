#pragma once
// A capture: the observations of one object (docs/design.md 2) with what is known about how they were taken.
// Every loader returns one: den::load_diligent (a DiLiGenT folder), den::make_synthetic_capture (the synthetic
// sphere) and den::load_scene_capture (a scene.json of a mesh, gathered in texture space). The helpers below
// reshape a capture without reloading it: perturbed normals, another dtype, the general model's P, and the
// split into training and held-out images.
#include <den/data/observations.h>
#include <den/synth/materials.h>

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace den {

/// Shapes: n_p points, m images, C = 1 or 3 colours, n_c true bases, K true materials. Floating tensors are in the
/// capture's dtype (float32 or float64) unless stated; an undefined tensor means the loader has no such fact.
struct Capture {
  std::string name;    ///< the object: "synthetic", the DiLiGenT folder's name without "PNG", the scene's folder
  std::string source;  ///< where it came from: the folder, the scene.json, or what the built-in sphere is
  /// I, P, L, M [n_p, m, ...] (and V for captures with cast shadows), as den/data/observations.h describes.
  Observations obs;
  /// The terms the observations are prepared under (den::prepare): the loader's request with the capture's own
  /// facts applied. colocated() is the rig's: true when the light sits on the camera (P is [n_p, m, 1]); Fresnel
  /// is off under a co-located rig (i.h = 1 makes F the constant F0).
  BrdfOptions brdf;
  /// The Schlick F0 the capture suggests for a fitted model (the synthetic sphere's: its first basis's, in the
  /// capture's dtype).
  double f0 = 0.04;
  int64_t height = 0, width = 0;  ///< image size H x W (texture-space captures: the atlas); 0: no image space
  /// [n_p] int64: row * width + col of each point, increasing (row 0 on top); -1 where a point has no pixel
  /// (the co-located sphere); undefined without an image space.
  torch::Tensor pixel_index;
  std::vector<std::string> image_names;  ///< [m] a name per image (the file's, or "light<j>")
  int bit_depth = 0;                     ///< 8 or 16 for quantised images, 0 for float pixels
  /// [n_p, 3] unit normals and [m, 3] unit directions towards the lights, in camera coordinates (x right, y up,
  /// z towards the camera), of a directional rig with the orthographic view o = (0, 0, 1): the geometry P was
  /// computed from. Undefined for co-located and texture-space captures.
  torch::Tensor normals, light_dirs;
  torch::Tensor saturated;  ///< [n_p, m] bool: observations masked as saturated (undefined: none)
  /// What the loader found and did: gathering (texture-space captures: covered, dropped and overlapping texels,
  /// rays, seconds) or cast shadows (DiLiGenT folders).
  nlohmann::json report;

  /// DiLiGenT folders (den/data/diligent.h).
  struct Diligent {
    torch::Tensor light_intensities;     ///< [m, 3]: the RGB intensity of each kept image's light
    std::vector<int64_t> image_indices;  ///< [m]: the kept images' 0-based rows in filenames.txt
  } diligent;

  /// The known answer of the synthetic sphere (den/data/synthetic.h): I = render(z_true, eval_bases(B_true with
  /// its materials' F0 under brdf), radiance) before noise and quantisation.
  torch::Tensor B_true;  ///< [n_s + 1, n_c, C]: NDF rows and the k_d row
  torch::Tensor z_true;  ///< [n_p, n_c], >= 0, rows sum to 1
  std::vector<SynthMaterial> materials;  ///< [n_c] the bases' materials, in basis order

  /// den synth's ground truth, when a scene.json names one (train/app/scene_capture.h), all float64.
  torch::Tensor material_weights;  ///< [n_p, K]: the true material weights of each point
  torch::Tensor material_ndfs;     ///< [K, n_theta]: each material's NDF (normalised, integral D cos = 1) ...
  torch::Tensor ndf_theta;         ///< [n_theta]: ... at these angles, radians
  std::vector<std::string> material_names;  ///< [K]
  /// [K] each material as den/synth/materials.h parses it (an analytic spec, or the absolute `.bsdf` path).
  std::vector<std::string> material_specs;
};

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
///  - "stride": every stride-th image, j % stride == stride - 1 (always the grid's last column; kept to compare).
/// Throws c10::Error for another name.
bool rotated_split(const std::string& split);

/// The held-out images of a capture of m images: one in every `stride` (0: none), spread as `split` says.
std::vector<int64_t> held_out_images(int64_t m, int64_t stride, const std::string& split = "rotated");

/// The observations of the images in `images` (0-based, along dim 1).
Observations select_images(const Observations& obs, const std::vector<int64_t>& images);

/// The complement of `images` in [0, m).
std::vector<int64_t> other_images(int64_t m, const std::vector<int64_t>& images);

}  // namespace den
