#pragma once
// A saved fit (train/app/run.h: SavedModel) made ready to render under new light, for den relight and its
// benchmark. Two kinds of capture, one model:
//   - a mesh capture (scene.json, texture space): the fitted weights become a weight texture (the fitted texels as
//     they are, the atlas's other texels from their nearest fitted neighbour on the surface, den/scene/
//     atlas_fill.h, and the rest of the texture by dilation, den/scene/texture_map.h) and the model is rendered from
//     any pinhole camera through den/render/mesh_render.h (Embree camera and shadow rays);
//   - a normal-map capture (DiLiGenT, the built-in sphere): image space, one point per pixel, the orthographic
//     view o = (0, 0, 1). A directional light is rendered by the fit's own renderer (FittedSvbrdf::render) on
//     observations built exactly as the loader builds them (den/data/geometry.h), so a capture's light gives back
//     the value den fit scores; an environment map by den/render/environment_shading.h, with no visibility beyond
//     each normal's hemisphere (the capture has no geometry to cast shadows).
#include <den/model/tabulated_svbrdf.h>
#include <den/render/environment_map.h>
#include <den/render/mesh_render.h>
#include <den/scene/texture_map.h>
#include <den/train/app/run.h>

#include <optional>

namespace den {

/// A mesh capture's fitted weights z [n_p, n_c] (rows at capture.pixel_index) over its whole texture: the fitted
/// texels as they are, the atlas's other texels from their nearest fitted texel on the surface (den/scene/
/// atlas_fill.h), the rest by dilation. What den relight samples and den export writes.
struct FittedTexture {
  TextureMap weights;
  int64_t filled_texels = 0;  ///< atlas texels the fit left out
};
FittedTexture fitted_weight_texture(const TriangleMesh& mesh, const Capture& capture, const torch::Tensor& z);

/// One image to render.
struct RelightShot {
  std::string name;
  /// The capture image whose camera a mesh capture renders from (unless `camera` is set); -1: none.
  int64_t view = -1;
  std::optional<PinholeCamera> camera;
  /// One light, or else the environment map (`envmap` not null).
  std::optional<SceneLight> light;
  const EnvironmentMap* envmap = nullptr;
  /// Radians about the world's +y axis (a turntable): a mesh capture's camera orbits the mesh's bounding-box
  /// centre; a normal-map capture's lighting turns about the capture frame's y axis.
  double rotation = 0;
};

struct RelitImage {
  torch::Tensor radiance;  ///< [H, W, 3] float32, linear
  torch::Tensor mask;      ///< [H, W] bool: pixels the object covers
  int64_t shadow_rays = 0; ///< shadow rays traced (mesh captures), for the benchmark's rates
  int64_t camera_rays = 0; ///< primary rays traced (mesh captures)
};

class RelightScene {
 public:
  /// Throws c10::Error when the fit cannot be relit as asked: a mesh capture needs a tabulated fit (den, rden,
  /// io); so does an environment map on a normal-map capture.
  explicit RelightScene(const SavedModel& saved);
  RelightScene(const RelightScene&) = delete;  // surface_ points into this object
  RelightScene& operator=(const RelightScene&) = delete;

  bool is_mesh() const { return mesh_.has_value(); }
  /// Whether relighting extrapolates beyond what the capture tested (a co-located fit off its axis:
  /// den/render/tabulated_surface.h, relightable_model).
  bool extrapolated() const { return extrapolated_; }
  int64_t n_images() const;
  /// The light of capture image `view`.
  SceneLight view_light(int64_t view) const;
  /// Image size of a render (normal-map captures: the capture's; mesh captures: the shot's camera).
  RelitImage render(const RelightShot& shot, const RenderOptions& options = {}) const;
  /// The photograph of capture image `view` [H, W, 3] float32 linear and where it is valid [H, W] bool (mesh:
  /// not saturated; normal maps: the capture's mask M of that image, which den fit scores).
  std::pair<torch::Tensor, torch::Tensor> photo(int64_t view) const;
  /// Mesh captures: the pixels of capture image `view`'s camera whose centre sees a texel den fit scored in that
  /// image (a valid observation: seen at o.n >= the gather's min_view_cosine, facing the light, unoccluded from the
  /// camera, not saturated): [H, W] bool, the like-for-like region of fit_psnr_db. Normal maps: the capture's M.
  torch::Tensor observed_pixels(int64_t view) const;
  /// den fit's PSNR (dB) for capture image `view`: its observations, the fit's renderer.
  double fit_psnr_db(int64_t view) const;
  /// Texels of the atlas the fit left out (too rarely observed; mesh captures), filled from their nearest fitted
  /// neighbour on the surface (den/scene/atlas_fill.h): extrapolated.
  int64_t filled_texels() const { return filled_texels_; }

 private:
  RelitImage render_normal_map(const RelightShot& shot, const RenderOptions& options) const;
  RelitImage render_mesh(const RelightShot& shot, const RenderOptions& options) const;

  const SavedModel* saved_;
  bool extrapolated_ = false;
  int64_t filled_texels_ = 0;
  std::optional<SceneDescription> scene_;
  std::optional<TriangleMesh> mesh_;
  std::shared_ptr<const RayScene> rays_;
  MeshSurface surface_;
  std::optional<TabulatedSvbrdf> model_;  ///< relightable_model of the fit's, when it is tabulated
};

}  // namespace den
