#pragma once
// Loading a capture as den fit and den eval name it (RunOptions::data): the built-in synthetic sphere, a
// DiLiGenT folder with cast shadows from its normals, or a scene.json capture of a mesh. The capture type and
// the helpers that reshape it are the data layer's (den/data/capture.h).
#include <den/data/capture.h>
#include <den/scene/normal_map_shadows.h>

#include <string>

namespace den {

struct CaptureOptions {
  CaptureOptions() = default;
  /// Leading images to drop (DiLiGenT's bear: 20).
  TORCH_ARG(int64_t, drop_first) = 0;
  /// The terms asked for: the loaders apply the capture's own facts (Capture::brdf).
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

}  // namespace den
