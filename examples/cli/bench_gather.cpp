// `den bench gather`: time gathering a scene.json capture into texture-space observations (den/scene/gather.h):
// the atlas, reading the images, the camera rays (closest hits: one depth map per view) and the shadow rays
// (occlusion towards point or directional lights), on 1 thread and on all, side by side in one run. Memory: the
// peak of live tensor storage (den::MemoryTracker) and the process's peak resident set (getrusage: it includes
// Embree's BVH, which is not tensor storage).
#include "commands.h"

#include <den/scene/gather.h>
#include <den/util/memory.h>

#include <sys/resource.h>

#include <iostream>
#include <nlohmann/json.hpp>

namespace den::cli {
namespace {

struct GatherArgs {
  std::string data;
  int64_t texture_size = GatherOptions().texture_size();
  int repeats = 1;
};

double peak_rss_mb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;  // Linux reports kilobytes
}

nlohmann::json one_run(const SceneDescription& scene, const GatherArgs& a, int threads) {
  at::set_num_threads(threads);
  MemoryTracker tracker;
  const int64_t base = tracker.current_bytes();
  tracker.reset_peak();
  GatherStats best;
  for (int r = 0; r < a.repeats; ++r) {
    auto t = gather_scene(scene, GatherOptions().texture_size(a.texture_size));
    if (r == 0 || t.stats.seconds_total < best.seconds_total) best = t.stats;
  }
  const double peak_mb = static_cast<double>(tracker.peak_bytes() - base) / (1024.0 * 1024.0);
  auto rate = [](int64_t rays, double s) { return s > 0 ? static_cast<double>(rays) / s : 0.0; };
  return {{"threads", threads},
          {"seconds", best.seconds_total},
          {"seconds_atlas", best.seconds_atlas},
          {"seconds_images", best.seconds_images},
          {"seconds_camera_rays", best.seconds_camera},
          {"seconds_shadow_rays", best.seconds_light},
          {"camera_rays", best.camera_rays},
          {"shadow_rays", best.shadow_rays},
          {"camera_rays_per_s", rate(best.camera_rays, best.seconds_camera)},
          {"shadow_rays_per_s", rate(best.shadow_rays, best.seconds_light)},
          {"covered_texels", best.covered_texels},
          {"peak_tensor_mb", peak_mb}};
}

void run_gather_bench(const GatherArgs& a, const GlobalOptions& global) {
  apply_threads(global);
  const int all = at::get_num_threads();
  const SceneDescription scene = read_scene(a.data);
  gather_scene(scene, GatherOptions().texture_size(a.texture_size));  // warm-up: file cache, allocator
  nlohmann::json runs = nlohmann::json::array();
  for (int threads : {1, all}) {
    auto r = one_run(scene, a, threads);
    std::cerr << "gather " << a.texture_size << "^2 atlas, " << scene.images.size() << " views, " << threads
              << " thread(s): " << r.at("seconds").get<double>() << " s; camera rays "
              << r.at("camera_rays_per_s").get<double>() / 1e6 << " M/s; shadow rays "
              << r.at("shadow_rays_per_s").get<double>() / 1e6 << " M/s; peak tensor storage "
              << r.at("peak_tensor_mb").get<double>() << " MB\n";
    runs.push_back(r);
    if (all == 1) break;
  }
  at::set_num_threads(all);
  nlohmann::json out = {{"data", a.data}, {"views", scene.images.size()}, {"texture_size", a.texture_size},
                        {"runs", runs}, {"peak_rss_mb", peak_rss_mb()}};
  if (runs.size() == 2)
    out["speedup_all_threads"] = runs[0].at("seconds").get<double>() / runs[1].at("seconds").get<double>();
  std::cout << out.dump() << std::endl;
}

}  // namespace

void add_gather_bench(CLI::App& bench, const GlobalOptions& global) {
  auto a = std::make_shared<GatherArgs>();
  auto* cmd = bench.add_subcommand("gather", "Time gathering a scene.json capture into texture space (rays/s, memory)");
  cmd->add_option("--data", a->data, "scene.json (e.g. written by den synth)")->required();
  cmd->add_option("--texture-size", a->texture_size, "texels per side of the atlas");
  cmd->add_option("--repeats", a->repeats, "runs per thread count (the fastest is reported)");
  add_json_flag(*cmd);
  cmd->callback([a, &global] { run_gather_bench(*a, global); });
}

}  // namespace den::cli
