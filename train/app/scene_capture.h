#pragma once
// A scene.json capture (den/scene/scene_description.h) as den fit sees it: gathered into texture-space
// observations (den/scene/gather.h), with den synth's ground truth when the scene names one.
#include <den/train/app/capture.h>

namespace den {

/// Read, gather and (if scene.ground_truth is set) attach the ground truth. The capture's image space is the
/// texture: height = width = texture_size, pixel_index = the kept texels. Under-observed texels are left out
/// and reported in capture.report (and on stderr).
Capture load_scene_capture(const std::string& path, const CaptureOptions& options);

/// den synth's ground truth at the texels `texel` [n_p] (int64 row * size + col of a size x size atlas): fills
/// material_weights, material_ndfs, ndf_theta and material_names of `capture`. The material map may have another
/// resolution: each texel centre reads the map's texel under it. Throws c10::Error naming the file and field.
void attach_ground_truth(Capture& capture, const std::string& path, const torch::Tensor& texel, int64_t size);

}  // namespace den
