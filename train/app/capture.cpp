#include <den/train/app/capture.h>

#include <den/data/diligent.h>
#include <den/data/synthetic.h>
#include <den/train/app/scene_capture.h>

namespace den {
namespace {

// The built-in sphere (den/data/synthetic.h): 3 materials under 40 directional lights or co-located views.
Capture builtin_capture(bool colocated, const CaptureOptions& options) {
  Capture c = make_synthetic_capture(SyntheticOptions()
                                         .n_c(3)
                                         .seed(options.seed())
                                         .rig(colocated ? SyntheticRig::Colocated : SyntheticRig::Directional)
                                         .brdf(BrdfOptions(options.brdf()).colocated(colocated)));
  c.name = colocated ? "synthetic-colocated" : "synthetic";
  c.source = colocated ? "built-in synthetic sphere (3 materials, 40 co-located flash views)"
                       : "built-in synthetic sphere (3 materials, 40 directional lights)";
  if (colocated) {
    // den fit reads normals and light directions as a directional rig's geometry (perturb_normals, relighting).
    c.normals = torch::Tensor();
    c.light_dirs = torch::Tensor();
  }
  for (int64_t j = 0; j < c.obs.m(); ++j) c.image_names.push_back("light" + std::to_string(j));
  return c;
}

// A DiLiGenT folder, with cast shadows from the normals' own height field (den/scene/normal_map_shadows.h).
Capture diligent_capture(const std::string& folder, const CaptureOptions& options) {
  Capture c = load_diligent(folder, DiligentOptions().drop_first(options.drop_first()).brdf(options.brdf()));
  if (!options.visibility()) return c;
  const auto shadows = cast_shadows(c.normals, c.pixel_index, c.height, c.width, c.light_dirs, options.shadows());
  c.obs.V = shadows.V.to(c.obs.I.scalar_type());
  c.report = {{"cast_shadows",
               {{"method", "height field (least squares over the mask, Cauchy-reweighted at discontinuities), "
                           "Embree shadow rays"},
                {"rays", shadows.rays},
                {"rays_per_observation", options.shadows().rays()},
                {"penumbra_deg", options.shadows().penumbra_deg()},
                {"offset_px", options.shadows().offset()},
                {"tolerance_px", options.shadows().tolerance()},
                {"integration_rms_residual_px", shadows.field.rms_residual},
                {"shadowed_fraction", shadows.shadowed_fraction},
                {"seconds", shadows.seconds}}}};
  return c;
}

}  // namespace

bool is_scene_capture(const std::string& data) { return data.size() > 5 && data.substr(data.size() - 5) == ".json"; }

Capture load_capture(const std::string& data, const CaptureOptions& options) {
  if (data.empty() || data == "builtin" || data == "builtin:colocated")
    return builtin_capture(data == "builtin:colocated", options);
  if (is_scene_capture(data)) return load_scene_capture(data, options);
  return diligent_capture(data, options);
}

}  // namespace den
