#pragma once
// One photograph of a scene.json capture as linear RGB: OpenEXR (channels R, G, B, or Y for grey) or PNG
// (8/16-bit, the stated transfer inverted), divided by the image's exposure.
#include <den/scene/scene_description.h>

#include <torch/torch.h>

namespace den {

struct SceneImagePixels {
  torch::Tensor rgb;        ///< [H, W, 3] float32 linear
  torch::Tensor saturated;  ///< [H, W] bool: a channel at the format's top (PNG: the largest code), else false
};

/// Load images[j] of `scene`. Throws c10::Error naming the file and the JSON field
/// ("scene.json: images[3].file (a.png): ...") for a missing or unreadable file, a size other than the camera's
/// width x height, missing colour channels, NaN or Inf or negative values.
SceneImagePixels load_scene_image(const SceneDescription& scene, size_t j);

}  // namespace den
