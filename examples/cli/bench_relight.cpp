// `den bench relight`: how long den relight takes to render a mesh fit (train/app/relight_scene.h) from one of the
// capture's cameras, rescaled to --size x --size pixels: under an environment map at --env-samples light samples
// per pixel (each a shadow ray through Embree and a BRDF evaluation of the blended tabulated bases), and under the
// view's own light for comparison. Prints seconds and rays per second; loading the model and capture is timed
// apart.
#include "commands.h"

#include <den/train/app/relight_scene.h>

#include <nlohmann/json.hpp>

#include <chrono>
#include <iostream>

namespace den::cli {
namespace {

struct RelightBenchArgs {
  std::string model, envmap;
  int64_t view = 0, size = 512, repeats = 1;
  int64_t env_samples = RenderOptions().spp(), primary = RenderOptions().samples_per_pixel();  // den relight's
};

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

void run_relight_bench(const RelightBenchArgs& a, const GlobalOptions& global) {
  apply_threads(global);
  auto t0 = std::chrono::steady_clock::now();
  const auto map = EnvironmentMap::read(a.envmap);
  const auto saved = load_saved_model(a.model);
  const RelightScene scene(saved);
  TORCH_CHECK(scene.is_mesh(), "den bench relight: ", saved.data, " is not a mesh capture");
  const double load_s = seconds_since(t0);
  const auto scene_json = read_scene(saved.data);
  TORCH_CHECK(a.view >= 0 && a.view < static_cast<int64_t>(scene_json.images.size()), "den bench relight: --view ",
              a.view, " is not an image of ", saved.data);
  auto cam = scene_json.images[static_cast<size_t>(a.view)].camera;
  const double sx = static_cast<double>(a.size) / cam.width, sy = static_cast<double>(a.size) / cam.height;
  cam.fx *= sx, cam.cx *= sx, cam.fy *= sy, cam.cy *= sy, cam.width = cam.height = a.size;
  const auto options = RenderOptions().spp(a.env_samples).samples_per_pixel(a.primary);
  nlohmann::json runs = nlohmann::json::array();
  for (const bool environment : {true, false}) {
    RelightShot shot;
    shot.camera = cam;
    if (environment) shot.envmap = &map;
    else shot.light = scene.view_light(a.view);
    double best = 1e300;
    RelitImage image;
    for (int64_t r = 0; r < a.repeats; ++r) {
      t0 = std::chrono::steady_clock::now();
      image = scene.render(shot, options);
      best = std::min(best, seconds_since(t0));
    }
    const double rays = static_cast<double>(image.camera_rays + image.shadow_rays);
    runs.push_back({{"lighting", environment ? "envmap" : "view light"},
                    {"seconds", best},
                    {"camera_rays", image.camera_rays},
                    {"shadow_rays", image.shadow_rays},
                    {"rays_per_s", rays / best},
                    {"covered_pixels", image.mask.sum().item<int64_t>()}});
  }
  std::cout << nlohmann::json({{"model", a.model}, {"envmap", a.envmap}, {"view", a.view}, {"size", a.size},
                               {"spp", a.env_samples}, {"samples_per_pixel", a.primary}, {"threads", at::get_num_threads()},
                               {"load_seconds", load_s}, {"repeats", a.repeats}, {"runs", runs}})
                   .dump()
            << "\n";
}

}  // namespace

void add_relight_bench(CLI::App& bench, const GlobalOptions& global) {
  auto a = std::make_shared<RelightBenchArgs>();
  auto* cmd = bench.add_subcommand("relight",
                                   "Time den relight on a mesh fit: an environment map at --env-samples, and a light");
  cmd->add_option("--model", a->model, "den fit --out folder (or den export .glb) of a mesh capture")->required();
  cmd->add_option("--envmap", a->envmap, "lat-long map (.exr or .hdr)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--view", a->view, "capture image whose camera is used");
  cmd->add_option("--size", a->size, "image width and height")->check(CLI::PositiveNumber);
  cmd->add_option("--env-samples", a->env_samples, "environment samples per pixel");
  refuse_renamed(*cmd, "--spp", "--env-samples");
  cmd->add_option("--samples-per-pixel", a->primary, "primary rays per pixel");
  cmd->add_option("--repeats", a->repeats, "renders per lighting (the fastest counts)")->check(CLI::PositiveNumber);
  add_json_flag(*cmd);
  cmd->callback([a, &global] { run_relight_bench(*a, global); });
}

}  // namespace den::cli
