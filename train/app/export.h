#pragma once
// den export as a library call: a saved fit as a binary glTF file (den/export/gltf_writer.h) that any glTF viewer
// shows, and that den eval and den relight read back as the fit itself.
//
// What a viewer sees: the capture's mesh (a normal-map capture: a quad of the image, den/export/gltf_writer.h's
// quad_mesh, with the capture's normals as a tangent-space normal map) and glTF's metallic-roughness material,
// its textures blended from each basis by the fitted weights (den/export/ggx_fit.h): base colour from k_d (a
// metal's from its specular colour), roughness = sqrt(alpha) of a GGX lobe fitted to the basis's tabulated NDF,
// metallic by derive_metallic. The GGX fit's relative error per basis is in the file and in run_export's summary:
// where a measured lobe is not GGX-shaped, the viewer's material is an approximation; den's own tables are exact.
//
// What den reads (DEN_svbrdf, schema "den-svbrdf" version 1):
//   data (JSON): {"format": "den-svbrdf", "version": 1, "model": <the fit's model.json>, "data": <the capture>,
//                 "kind": "mesh" | "normal_map", "texture": {"height", "width"}, "bases": [per basis: alpha,
//                 roughness, k_s, ggx_relative_error, metallic, base_color], "filled_texels": <count>}
//   tensors:     "state.<key>": every tensor of FittedSvbrdf::state() (B*, z, F0 and the options), exactly;
//                "points" [n_p] int64: the capture's point of each row of z (texel or pixel row * width + col);
//                "weight_texture" [H, W, n_c] float32: z over the whole texture (unfitted texels filled: mesh
//                captures from the nearest fitted texel on the surface, then by dilation; normal maps by
//                dilation), what den relight samples.
#include <nlohmann/json.hpp>

#include <string>

namespace den {

struct ExportOptions {
  ExportOptions() = default;
  TORCH_ARG(std::string, model) = "";  ///< the den fit --out folder
  TORCH_ARG(std::string, data) = "";   ///< the capture ("" = the one the model was fitted to)
  TORCH_ARG(std::string, gltf) = "";   ///< the .glb to write
};

/// Write the file (atomically: all or nothing) and return a summary: the file, the bases' glTF parameters and
/// GGX fit errors, texture size, seconds. Throws c10::Error for a fit that is not tabulated (dsc, acls), a model
/// folder missing a file, or an output that cannot be written.
nlohmann::json run_export(const ExportOptions& options);

}  // namespace den
