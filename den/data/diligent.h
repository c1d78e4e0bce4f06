#pragma once
// DiLiGenT photometric-stereo captures (Shi et al. 2016; docs/design.md 8) as Observations.
//
// Folder layout (the original release's <object>PNG folders and the cropped copies that PS-FCN distributes):
//  - filenames.txt         one image file name per non-blank line (m lines), relative to the folder;
//  - light_directions.txt  m rows of 3 numbers: unit vectors towards the light, camera coordinates (x right,
//                          y up, z towards the camera);
//  - light_intensities.txt m rows of 3 numbers: the light's RGB intensity (> 0);
//  - mask.png              object mask, H x W, any channel nonzero = object;
//  - Normal_gt.mat         MATLAB v5 file holding Normal_gt, an H x W x 3 double array of unit normals in the
//                          same camera coordinates, row 0 at the top of the image;
//  - the m images          H x W linear RGB (or RGBA, alpha ignored) PNGs, all 8-bit or all 16-bit.
//
// Model of the rig: directional lights and an orthographic camera looking down -z, so the direction to the
// camera is o = (0, 0, 1) at every point. DiLiGenT's image formation is pixel = intensity_rgb * radiance, i.e.
// the irradiance of image j is its RGB intensity: L_xj = light_intensities[j] for every point x.
#include <den/data/capture.h>

#include <cstdint>
#include <string>
#include <vector>

namespace den {

struct DiligentOptions {
  DiligentOptions() = default;
  /// Leave out the first k images (bear's first 20 are faulty in the original release).
  TORCH_ARG(int64_t, drop_first) = 0;
  /// Further images to leave out, 0-based indices into filenames.txt (may overlap drop_first).
  TORCH_ARG(std::vector<int64_t>, drop_images);
  /// An observation is valid only where i.n > min_cosine. The default is den::kMinDmCosine (1e-3, about 89.94
  /// degrees), the same floor DM applies: observations at or below the horizon carry no reflectance (the
  /// point is in attached shadow), and nearly grazing ones turn pixel noise into huge I / (L (i.n)).
  TORCH_ARG(double, min_cosine) = kMinDmCosine;
  /// An observation is invalid where any colour channel is >= saturation (a fraction of full scale): the
  /// sensor clipped there, so the pixel is a lower bound, not a measurement. 0.99 marks 8-bit values >= 253
  /// and 16-bit values >= 64880; a value above 1 disables the test.
  TORCH_ARG(double, saturation) = 0.99;
  /// float32 or float64: dtype of every floating output tensor.
  TORCH_ARG(torch::ScalarType, dtype) = torch::kFloat32;
  /// Stored in the capture (colocated must be false: DiLiGenT's lights are not at the camera).
  TORCH_ARG(BrdfOptions, brdf);
};

/// Load a DiLiGenT folder. Points are the pixels inside mask.png whose ground-truth normal is finite and
/// non-zero (normals are renormalised to unit length). Images are decoded in parallel (at::parallel_for).
/// Every missing or malformed file throws c10::Error naming it: a missing file, tables whose row counts
/// disagree with filenames.txt, a non-numeric value, a zero light direction or a non-positive intensity, an
/// image or mask of the wrong size, a non-RGB image, mixed bit depths, a MAT-file without Normal_gt or with
/// dimensions other than H x W x 3, or no valid point at all.
///
/// The capture (den/data/capture.h), floating tensors in options.dtype():
///   obs           I [n_p, m, 3]: linear pixel values in [0, 1] (8-bit k / 255, 16-bit k / 65535), raw also where
///                 masked; P [n_p, m, 4] = cosines_from_directions(normal, light, o); L [n_p, m, 3]: the light
///                 intensities (an expanded view of diligent.light_intensities, no copy); M [n_p, m] bool =
///                 i.n > min_cosine & o.n > 0 & !saturated; V undefined;
///   height, width the image size H x W; pixel_index [n_p] int64, row * width + col, increasing (row 0 on top);
///   normals       [n_p, 3] unit ground-truth normals (x right, y up, z towards the camera);
///   light_dirs    [m, 3] unit directions towards the lights (the kept images);
///   saturated     [n_p, m] bool: some channel >= saturation (already excluded from M);
///   image_names   [m] file names of the kept images, as in filenames.txt; bit_depth 8 or 16;
///   diligent      light_intensities [m, 3] and image_indices [m] (rows in filenames.txt) of the kept images;
///   name          the folder's name without a trailing "PNG" ("ball" for ".../ballPNG"); source the folder;
///   brdf          options.brdf(): pass it to den::prepare; f0 the default 0.04.
Capture load_diligent(const std::string& folder, const DiligentOptions& options = {});

}  // namespace den
