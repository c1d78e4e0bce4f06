#include <den/train/app/scene_capture.h>

#include <den/io/exr.h>
#include <den/io/json_fields.h>
#include <den/scene/gather.h>

#include <filesystem>
#include <iostream>

namespace den {
namespace fs = std::filesystem;

namespace {

nlohmann::json gather_report(const TextureCapture& t, const GatherOptions& g) {
  const auto& s = t.stats;
  return {{"kind", "texture"},
          {"texture_size", g.texture_size()},
          {"visibility", g.visibility()},
          {"min_observations", g.min_observations()},
          {"covered_texels", s.covered_texels},
          {"kept_texels", t.atlas.n_p()},
          {"under_observed_texels", t.dropped_texels.numel()},
          {"overlapping_texels", s.overlapping_texels},
          {"camera_rays", s.camera_rays},
          {"shadow_rays", s.shadow_rays},
          {"valid_observations", t.obs.M.sum().item<int64_t>()},
          {"under_observed_texel_list", std::vector<int64_t>(t.dropped_texels.data_ptr<int64_t>(),
                                                              t.dropped_texels.data_ptr<int64_t>() +
                                                                  t.dropped_texels.numel())},
          {"seconds", {{"atlas", s.seconds_atlas}, {"images", s.seconds_images}, {"camera_rays", s.seconds_camera},
                       {"shadow_rays", s.seconds_light}, {"total", s.seconds_total}}}};
}

}  // namespace

void attach_ground_truth(Capture& c, const std::string& path, const torch::Tensor& texel, int64_t size) {
  const auto doc = JsonField::parse_file(path);
  const JsonField root(doc, path, "");
  const int64_t gt_size = root["texture_size"].integer(1);
  const JsonField mats = root["materials"];
  const size_t K = mats.size();
  if (K == 0) mats.fail("expected at least one material");
  const std::string map_file = (fs::path(path).parent_path() / root["material_map"].string()).string();
  const ExrImage map = read_exr(map_file);
  TORCH_CHECK(map.pixels.size(0) == gt_size && map.pixels.size(1) == gt_size, map_file, ": the material map is ",
              map.pixels.size(1), " x ", map.pixels.size(0), "; ", path, ": texture_size says ", gt_size);
  std::vector<torch::Tensor> planes, ndfs;
  torch::Tensor theta;
  for (size_t k = 0; k < K; ++k) {
    planes.push_back(map.channel("m" + std::to_string(k)));
    const JsonField ndf = mats[k]["ndf"];
    auto t = torch::tensor(ndf["theta_h"].numbers(), torch::kFloat64);
    auto d = torch::tensor(ndf["D"].numbers(static_cast<size_t>(t.numel())), torch::kFloat64);
    if (k == 0) theta = t;
    TORCH_CHECK(t.numel() == theta.numel() && torch::allclose(t, theta), path, ": materials[", k,
                "].ndf.theta_h: expected the same samples as materials[0]");
    ndfs.push_back(d);
    c.material_names.push_back(mats[k]["name"].string());
    const bool measured = mats[k]["kind"].string() == "rgl";
    c.material_specs.push_back(measured ? mats[k]["file"].string() : mats[k]["spec"].string());
  }
  // Each texel centre (uv of the fit's atlas) reads the ground-truth texel under it.
  auto row = torch::div(texel, size, "floor"), col = texel - row * size;
  auto to_gt = [&](const torch::Tensor& i) {
    return ((i.to(torch::kFloat64) + 0.5) * (static_cast<double>(gt_size) / size)).floor().to(torch::kInt64).clamp(0, gt_size - 1);
  };
  auto gt_index = to_gt(row) * gt_size + to_gt(col);
  auto w = torch::stack(planes, 2).view({gt_size * gt_size, static_cast<int64_t>(K)}).to(torch::kFloat64);
  c.material_weights = w.index_select(0, gt_index).contiguous();
  c.material_ndfs = torch::stack(ndfs);
  c.ndf_theta = theta;
}

Capture load_scene_capture(const std::string& path, const CaptureOptions& options) {
  const SceneDescription scene = read_scene(path);
  const auto g = GatherOptions().texture_size(options.texture_size()).visibility(options.visibility());
  TextureCapture t = gather_scene(scene, g);
  Capture c;
  c.report = gather_report(t, g);
  c.name = fs::path(path).parent_path().filename().string();
  if (c.name.empty()) c.name = fs::path(path).stem().string();
  c.source = path;
  c.obs = std::move(t.obs);
  c.brdf = BrdfOptions(options.brdf())
               .colocated(t.brdf.colocated())
               .fresnel(options.brdf().fresnel() && !t.brdf.colocated());
  c.height = c.width = g.texture_size();
  c.pixel_index = t.atlas.texel;
  // Output images are named after the photographs' file names (not their folders).
  for (const auto& name : t.image_names) c.image_names.push_back(fs::path(name).filename().string());
  if (t.dropped_texels.numel() > 0)
    std::cerr << path << ": " << t.dropped_texels.numel() << " of " << t.stats.covered_texels
              << " texels are seen in fewer than " << g.min_observations()
              << " images and are left out of the fit (den fit --out lists them in capture.json)\n";
  if (!scene.ground_truth.empty()) attach_ground_truth(c, scene.resolve(scene.ground_truth), c.pixel_index, c.height);
  return c;
}

}  // namespace den
