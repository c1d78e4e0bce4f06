// `den synth`: render a synthetic multi-view capture of a glTF mesh with known materials (den/synth/synth.h) and
// print a JSON summary.
#include "commands.h"

#include <den/synth/materials.h>
#include <den/synth/synth.h>

#include <iostream>
#include <sstream>

namespace den::cli {
namespace {

// Every default is the library's (SynthOptions): one source.
const SynthOptions kSynth;

struct SynthArgs {
  std::string mesh = kSynth.mesh(), out = kSynth.out(), materials;
  std::string lights = rig_lights_name(kSynth.lights()), rig = rig_layout_name(kSynth.rig());
  int64_t views = kSynth.views(), image_size = kSynth.image_size(), texture_size = kSynth.texture_size();
  int64_t samples_per_pixel = kSynth.samples_per_pixel();
  uint64_t seed = kSynth.seed();
  double border_width = kSynth.border_width();
  double full_well = kSynth.full_well(), read_noise = kSynth.read_noise(), distance = kSynth.distance();
  double light_angle = kSynth.light_angle_deg(), peak = kSynth.peak();
  bool png = kSynth.scene_png(), half = kSynth.exr_pixel_type() == ExrPixelType::Half, json = false;
  SynthArgs() {
    for (const auto& m : kSynth.materials()) materials += (materials.empty() ? "" : ",") + m;
  }
};

std::vector<std::string> split_list(const std::string& text) {
  std::vector<std::string> parts;
  std::stringstream in(text);
  std::string part;
  while (std::getline(in, part, ','))
    if (!part.empty()) parts.push_back(part);
  return parts;
}

void run_synth(const SynthArgs& a, const GlobalOptions& global) {
  apply_threads(global);
  auto options = SynthOptions(kSynth)
                     .mesh(a.mesh)
                     .materials(split_list(a.materials))
                     .views(a.views)
                     .lights(parse_rig_lights(a.lights))
                     .rig(parse_rig_layout(a.rig))
                     .seed(a.seed)
                     .image_size(a.image_size)
                     .texture_size(a.texture_size)
                     .samples_per_pixel(a.samples_per_pixel)
                     .distance(a.distance)
                     .light_angle_deg(a.light_angle)
                     .peak(a.peak)
                     .border_width(a.border_width)
                     .full_well(a.full_well)
                     .read_noise(a.read_noise)
                     .exr_pixel_type(a.half ? ExrPixelType::Half : ExrPixelType::Float)
                     .scene_png(a.png)
                     .out(a.out);
  const auto summary = synthesise(options).summary;
  std::cout << (a.json ? summary.dump() : summary.dump(2)) << std::endl;
}

}  // namespace

void add_synth_command(CLI::App& app, const GlobalOptions& global) {
  auto args = std::make_shared<SynthArgs>();
  auto* cmd = app.add_subcommand("synth", "Render a synthetic multi-view capture of a glTF mesh with ground truth");
  std::string presets;
  for (const auto& p : synth_preset_names()) presets += (presets.empty() ? "" : ", ") + p;
  cmd->add_option("--mesh", args->mesh, ".gltf or .glb with TEXCOORD_0")->required();
  cmd->add_option("--materials", args->materials,
                  "comma-separated material specs: a .bsdf file, a preset (" + presets +
                      ") or ggx:alpha=A:kd=R/G/B:ks=S:f0=F");
  cmd->add_option("--views", args->views, "number of views");
  cmd->add_option("--lights", args->lights, "colocated (flash) or point (off the camera)")
      ->check(CLI::IsMember({"colocated", "point"}));
  cmd->add_option("--rig", args->rig, "view layout: sphere (Fibonacci) or turntable (rings)")
      ->check(CLI::IsMember({"sphere", "turntable"}));
  cmd->add_option("--seed", args->seed, "seeds the layout, the point lights and the noise");
  cmd->add_option("--image-size", args->image_size, "square image size, pixels");
  cmd->add_option("--texture-size", args->texture_size, "ground-truth map size, texels");
  cmd->add_option("--samples-per-pixel", args->samples_per_pixel,
                  "primary rays per pixel, a perfect square (stratified grid)");
  refuse_renamed(*cmd, "--spp", "--samples-per-pixel");
  cmd->add_option("--distance", args->distance, "camera distance, in bounding-sphere radii");
  cmd->add_option("--light-angle", args->light_angle, "point lights: degrees off the camera direction");
  cmd->add_option("--peak", args->peak, "brightest noiseless pixel of the capture");
  cmd->add_option("--border-width", args->border_width, "width of the soft blend between materials, in bounding radii");
  cmd->add_option("--full-well", args->full_well, "electrons at full scale (0: no shot noise)");
  cmd->add_option("--read-noise", args->read_noise, "read noise sigma, fraction of full scale");
  cmd->add_flag("--png", args->png, "scene.json references the 16-bit PNGs instead of the EXRs");
  cmd->add_flag("--half", args->half, "store the EXR images as half floats");
  cmd->add_option("--out", args->out, "output folder")->required();
  add_json_flag(*cmd, args->json);
  cmd->callback([args, &global] { run_synth(*args, global); });
}

}  // namespace den::cli
