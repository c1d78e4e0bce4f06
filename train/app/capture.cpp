#include <den/train/app/capture.h>

#include <den/data/diligent.h>
#include <den/data/geometry.h>
#include <den/data/synthetic.h>
#include <den/scene/normal_map_shadows.h>
#include <den/train/app/scene_capture.h>

#include <algorithm>

namespace den {

bool is_scene_capture(const std::string& data) { return data.size() > 5 && data.substr(data.size() - 5) == ".json"; }

Capture load_capture(const std::string& data, const CaptureOptions& options) {
  Capture c;
  if (data.empty() || data == "builtin" || data == "builtin:colocated") {
    const bool colocated = data == "builtin:colocated";
    auto s = make_synthetic_capture(SyntheticOptions()
                                        .n_c(3)
                                        .seed(options.seed())
                                        .rig(colocated ? SyntheticRig::Colocated : SyntheticRig::Directional)
                                        .brdf(BrdfOptions(options.brdf()).colocated(colocated)));
    c.name = colocated ? "synthetic-colocated" : "synthetic";
    c.source = colocated ? "built-in synthetic sphere (3 materials, 40 co-located flash views)"
                         : "built-in synthetic sphere (3 materials, 40 directional lights)";
    c.obs = s.obs;
    c.brdf = s.brdf;
    c.f0 = s.f0[0].item<double>();
    c.height = s.height;
    c.width = s.width;
    c.pixel_index = s.pixel_index;
    c.B_true = s.B_true;
    c.z_true = s.z_true;
    if (!colocated) {
      c.normals = s.normals;
      c.light_dirs = s.light_dirs;
    }
    for (int64_t j = 0; j < s.obs.m(); ++j) c.image_names.push_back("light" + std::to_string(j));
    return c;
  }
  if (is_scene_capture(data)) return load_scene_capture(data, options);
  auto d = load_diligent(data, DiligentOptions().drop_first(options.drop_first()).brdf(options.brdf()));
  c.name = d.name;
  c.source = data;
  c.obs = d.obs;
  c.brdf = d.brdf;
  c.height = d.height;
  c.width = d.width;
  c.pixel_index = d.pixel_index;
  c.image_names = d.image_names;
  c.bit_depth = d.bit_depth;
  c.normals = d.normals;
  c.light_dirs = d.light_dirs;
  c.saturated = d.saturated;
  if (options.visibility()) {
    // Cast shadows from the normals' own height field (den/scene/normal_map_shadows.h).
    const auto shadows = cast_shadows(d.normals, d.pixel_index, d.height, d.width, d.light_dirs, options.shadows());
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
  }
  return c;
}

Capture perturb_normals(const Capture& capture, double amplitude_deg, uint64_t seed) {
  TORCH_CHECK(capture.normals.defined() && capture.light_dirs.defined() && !capture.brdf.colocated(),
              "perturb_normals: ", capture.source, " has no normals and light directions of a directional rig");
  TORCH_CHECK(amplitude_deg >= 0 && amplitude_deg < 90, "perturb_normals: amplitude must be in [0, 90) degrees, got ",
              amplitude_deg);
  Capture c = capture;
  auto n = capture.normals.to(torch::kFloat64);
  auto gen = at::detail::createCPUGenerator(seed);
  auto theta = torch::acos(n.select(1, 2).clamp(-1.0, 1.0));
  auto phi = torch::atan2(n.select(1, 1), n.select(1, 0));
  auto delta = (torch::rand({n.size(0)}, gen, torch::dtype(torch::kFloat64)) * 2 - 1) * (amplitude_deg * M_PI / 180.0);
  // Keep the normal facing the camera: a polar angle past 90 degrees would turn the point away from the view.
  auto theta_new = (theta + delta).clamp(0.0, 89.9 * M_PI / 180.0);
  auto n_new = torch::stack({torch::sin(theta_new) * torch::cos(phi), torch::sin(theta_new) * torch::sin(phi),
                             torch::cos(theta_new)}, 1);
  auto wi = capture.light_dirs.to(torch::kFloat64).unsqueeze(0);          // [1, m, 3]
  auto wo = torch::tensor({0.0, 0.0, 1.0}, torch::kFloat64).view({1, 1, 3});
  auto P = cosines_from_directions(n_new.unsqueeze(1), wi, wo);           // [n_p, m, 4]
  auto M = (P.select(2, 0) > kMinDmCosine) & (P.select(2, 1) > 0);
  if (capture.saturated.defined()) M = M & ~capture.saturated;
  c.obs.P = P.to(capture.obs.P.scalar_type()).contiguous();
  c.obs.M = M.contiguous();
  c.normals = n_new.to(capture.normals.scalar_type());
  return c;
}

Capture expand_colocated(const Capture& capture) {
  if (!capture.brdf.colocated()) return capture;
  Capture c = capture;
  auto cos_i = capture.obs.P.select(2, 0);
  c.obs.P = torch::stack({cos_i, cos_i, cos_i, torch::ones_like(cos_i)}, 2).contiguous();
  c.brdf.colocated(false);
  return c;
}

Capture with_dtype(const Capture& capture, torch::ScalarType dtype) {
  Capture c = capture;
  c.obs.I = capture.obs.I.to(dtype);
  c.obs.P = capture.obs.P.to(dtype);
  c.obs.L = capture.obs.L.to(dtype);
  if (capture.obs.V.defined()) c.obs.V = capture.obs.V.to(dtype);
  return c;
}

bool rotated_split(const std::string& split) {
  TORCH_CHECK(split == "rotated" || split == "stride", "den: the held-out split must be rotated or stride, got '",
              split, "'");
  return split == "rotated";
}

std::vector<int64_t> held_out_images(int64_t m, int64_t stride, const std::string& split) {
  const bool rotate = rotated_split(split);
  std::vector<int64_t> out;
  if (stride <= 0) return out;
  for (int64_t j = 0; j < m; ++j)
    if ((j + (rotate ? j / stride : 0)) % stride == stride - 1) out.push_back(j);
  return out;
}

std::vector<int64_t> other_images(int64_t m, const std::vector<int64_t>& images) {
  std::vector<char> listed(static_cast<size_t>(std::max<int64_t>(m, 0)), 0);  // linear: captures of 1e6 images
  for (int64_t j : images)
    if (j >= 0 && j < m) listed[static_cast<size_t>(j)] = 1;
  std::vector<int64_t> out;
  for (int64_t j = 0; j < m; ++j)
    if (!listed[static_cast<size_t>(j)]) out.push_back(j);
  return out;
}

Observations select_images(const Observations& obs, const std::vector<int64_t>& images) {
  auto idx = torch::tensor(images, torch::kInt64);
  auto L = obs.L;
  if (L.dim() == 3 && L.size(1) == obs.m()) {
    // One irradiance per image broadcast over the points (DiLiGenT's lights): select from the one row and keep
    // it broadcast, instead of a [n_p, k, C] copy (prepare reads L through its strides).
    if (L.size(0) > 1 && L.stride(0) == 0) L = L.narrow(0, 0, 1).index_select(1, idx).expand({L.size(0), -1, -1});
    else L = L.index_select(1, idx).contiguous();
  }
  Observations out{obs.I.index_select(1, idx).contiguous(), obs.P.index_select(1, idx).contiguous(), L,
                   obs.M.index_select(1, idx).contiguous()};
  if (obs.V.defined()) out.V = obs.V.index_select(1, idx).contiguous();
  return out;
}

}  // namespace den
