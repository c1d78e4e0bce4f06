#pragma once
// den relight as a library call: render a saved fit (a den fit --out folder) under new light, from the capture's
// cameras or a new one, and write what it rendered: linear OpenEXR, a display-referred PNG and, where the capture
// photographed the same view under the same light, the comparison (psnr_db).
#include <den/render/mesh_render.h>

#include <nlohmann/json.hpp>

#include <string>

namespace den {

struct RelightOptions {
  RelightOptions() = default;
  TORCH_ARG(std::string, model) = "";  ///< the den fit --out folder
  TORCH_ARG(std::string, data) = "";   ///< the capture ("" = the one the model was fitted to)
  TORCH_ARG(std::string, out) = "";    ///< output folder (required)
  /// Capture image K: a mesh capture renders from its camera; without --light or --envmap the shot takes its
  /// light too, and its photograph is the reference for psnr_db. -1: none.
  TORCH_ARG(int64_t, view) = -1;
  /// Every held-out image of the fit's split, as --view K each: psnr_db pools their valid pixels.
  TORCH_ARG(bool, held_out) = false;
  TORCH_ARG(std::string, camera) = "";  ///< a camera JSON (mesh captures; as scene.json's images[j].camera)
  TORCH_ARG(std::string, light) = "";   ///< a light JSON (one light or an array: one image each)
  TORCH_ARG(std::string, envmap) = "";  ///< a lat-long .exr or .hdr map
  /// Frames of a turntable (0: none): the first shot again at rotations 2 pi k / frames about +y.
  TORCH_ARG(int64_t, turntable) = 0;
  /// samples_per_pixel (primary rays), spp (environment samples per pixel), seed.
  TORCH_ARG(RenderOptions, render) = RenderOptions();
};

/// Render and write as `options` say; returns the summary den relight prints: "files" (every file written),
/// "images" (per image: name, light, reference view, psnr_db and den fit's psnr for that view where there is a
/// reference), "psnr_db" (pooled over the references), "tone_map", "seconds", "extrapolated". Throws c10::Error
/// before rendering for bad input (a model folder missing a file, an unwritable output folder, a bad map, light
/// or camera file, a view out of range), and writes every file atomically, the summary relight.json last.
nlohmann::json run_relight(const RelightOptions& options);

}  // namespace den
