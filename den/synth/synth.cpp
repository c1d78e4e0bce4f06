#include <den/synth/synth.h>

#include <den/io/files.h>
#include <den/io/png.h>
#include <den/scene/atlas.h>
#include <den/scene/mesh.h>
#include <den/scene/scene_description.h>
#include <den/synth/ground_truth.h>
#include <den/synth/render.h>

#include <ATen/CPUGeneratorImpl.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>

namespace den {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

RigOptions rig_options(const SynthOptions& o) {
  return RigOptions()
      .layout(o.rig())
      .lights(o.lights())
      .views(o.views())
      .image_size(o.image_size())
      .distance(o.distance())
      .light_angle_deg(o.light_angle_deg())
      .seed(o.seed() + 1);  // its own stream: the layout takes seed, the noise seed + 2
}

RenderOptions render_options(const SynthOptions& o) { return RenderOptions().samples_per_pixel(o.samples_per_pixel()); }

void check_options(const SynthOptions& o) {
  TORCH_CHECK(!o.out().empty(), "den synth: out expected an output folder, got none");
  TORCH_CHECK(!fs::exists(o.out()) || fs::is_directory(o.out()), "den synth: out '", o.out(),
              "' exists and is not a folder");
  TORCH_CHECK(!o.mesh().empty(), "den synth: mesh expected a .gltf or .glb file, got none");
  TORCH_CHECK(is_regular_file(o.mesh()), "den synth: mesh '", o.mesh(), "' does not exist or is not a file");
  TORCH_CHECK(!o.materials().empty(), "den synth: materials expected at least one spec");
  TORCH_CHECK(o.image_size() >= 8, "den synth: image_size expected >= 8, got ", o.image_size());
  // 8192^2 texels x K float32 channels is already 256 MiB per material: larger maps are not a test capture.
  TORCH_CHECK(o.texture_size() >= 8 && o.texture_size() <= 8192, "den synth: texture_size expected in [8, 8192], got ",
              o.texture_size());
  TORCH_CHECK(o.peak() > 0.0 && o.peak() <= 1.0, "den synth: peak expected in (0, 1], got ", o.peak());
  TORCH_CHECK(o.full_well() >= 0.0 && std::isfinite(o.full_well()),
              "den synth: full_well expected >= 0 electrons, got ", o.full_well());
  TORCH_CHECK(o.read_noise() >= 0.0 && std::isfinite(o.read_noise()), "den synth: read_noise expected >= 0, got ",
              o.read_noise());
  TORCH_CHECK(o.cells_per_material() >= 1, "den synth: cells_per_material expected >= 1, got ", o.cells_per_material());
  TORCH_CHECK(o.border_width() > 0.0 && o.border_width() <= 0.5, "den synth: border_width expected in (0, 0.5], got ",
              o.border_width());
  check_rig_options(rig_options(o));
  check_render_options(render_options(o));
}

// The sensor model of synth.h, applied in place to every view.
void add_noise(std::vector<torch::Tensor>& images, const SynthOptions& o) {
  auto gen = at::detail::createCPUGenerator(o.seed() + 2);
  // float32 throughout: the noise is >= 5e-4 of full scale, float32's rounding 6e-8 relative.
  for (auto& img : images) {
    auto noisy = img.clone();
    if (o.full_well() > 0.0)
      noisy += torch::sqrt(img.clamp_min(0.0) / o.full_well()) * torch::randn(img.sizes(), gen, img.options());
    if (o.read_noise() > 0.0) noisy += o.read_noise() * torch::randn(img.sizes(), gen, img.options());
    img = noisy.clamp_(0.0, 1.0);
  }
}

std::string view_name(size_t i, const char* ext) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "view_%03zu.%s", i, ext);
  return std::string("images/") + buf;
}

nlohmann::json rig_record(const SynthOptions& o, const std::vector<RigView>& views, const std::array<double, 3>& c,
                          double radius, double intensity) {
  return {{"layout", rig_layout_name(o.rig())},
          {"lights", rig_lights_name(o.lights())},
          {"views", o.views()},
          {"image_size", o.image_size()},
          {"samples_per_pixel", o.samples_per_pixel()},
          {"distance_radii", o.distance()},
          {"bounding_centre", c},
          {"bounding_radius", radius},
          {"focal_px", views.front().camera.fx},
          {"light_angle_deg", o.lights() == RigLights::Point ? nlohmann::json(o.light_angle_deg()) : nlohmann::json()},
          {"intensity", intensity},
          {"peak", o.peak()},
          {"seed", o.seed()}};
}

nlohmann::json layout_record(const MaterialLayout& layout, const torch::Tensor& area) {
  auto seeds = layout.seeds().contiguous();
  nlohmann::json cells = nlohmann::json::array();
  for (int64_t i = 0; i < seeds.size(0); ++i)
    cells.push_back({{"position", {seeds[i][0].item<double>(), seeds[i][1].item<double>(), seeds[i][2].item<double>()}},
                     {"material", layout.cell_material()[i].item<int64_t>()}});
  std::vector<double> fractions(area.data_ptr<double>(), area.data_ptr<double>() + area.numel());
  return {{"kind", "voronoi-surface"},
          {"weights", "softmax_k(-s_k / tau), s_k the distance in space to the bisector with material k's nearest "
                      "cell, tau = border_width / 4; baked at each texel's surface point, read back bilinearly"},
          {"border_width", layout.border_width()},
          {"border_width_units", "mesh units (SynthOptions::border_width times the bounding radius)"},
          {"cells", cells},
          {"area_fraction", fractions}};
}

// What the input yields once checked: the parsed materials, the mesh and its UV atlas.
struct SynthInput {
  std::vector<SynthMaterial> materials;
  TriangleMesh mesh;
  TextureAtlas atlas;
};

// Everything that can be wrong with the input, checked before any file is touched.
SynthInput read_input(const SynthOptions& o) {
  check_options(o);
  SynthInput in;
  for (const auto& spec : o.materials()) in.materials.push_back(SynthMaterial::parse(spec));
  // UVs outside the unit tile repeat: rasterise_atlas and the layout both wrap them.
  in.mesh = load_gltf(o.mesh());
  in.atlas = rasterise_atlas(in.mesh, o.texture_size());
  const int64_t k = static_cast<int64_t>(in.materials.size());
  TORCH_CHECK(in.atlas.n_p() >= k * o.cells_per_material(), "den synth: the ", o.texture_size(), "^2 atlas of '",
              o.mesh(), "' covers ", in.atlas.n_p(), " texels, fewer than the ", k * o.cells_per_material(),
              " layout cells: use a larger texture_size");
  for (const auto& m : in.materials) (void)material_ground_truth(m);  // throws for an NDF that cannot be normalised
  return in;
}

// Every view at unit light intensity, and the brightest pixel among them (> 0, else no view sees a lit point).
struct UnitRenders {
  std::vector<torch::Tensor> images;
  double brightest = 0.0;
};
UnitRenders render_views(const SynthScene& scene, const std::vector<RigView>& views, const SynthOptions& o) {
  UnitRenders r;
  const MeshSurface surface = scene.surface();
  for (const auto& view : views) {
    r.images.push_back(render_view(surface, view.camera, view.light, render_options(o)).radiance);
    r.brightest = std::max(r.brightest, r.images.back().max().item<double>());
  }
  TORCH_CHECK(r.brightest > 0.0, "den synth: no view sees a lit point of '", o.mesh(), "'");
  return r;
}

// Write every view (EXR and 16-bit PNG) under out/images; returns the scene description of the views, their
// lights at the capture's one `intensity`.
SceneDescription write_views(const SynthOptions& o, const std::vector<torch::Tensor>& images,
                             const std::vector<RigView>& views, double intensity) {
  const fs::path out(o.out());
  fs::create_directories(out / "images");
  SceneDescription desc;
  desc.mesh = fs::absolute(o.mesh()).lexically_normal().string();
  const auto exr_options = ExrWriteOptions().pixel_type(o.exr_pixel_type());
  for (size_t i = 0; i < images.size(); ++i) {
    write_exr((out / view_name(i, "exr")).string(), images[i], {"R", "G", "B"}, exr_options);
    // zlib level 3: on these noisy 16-bit images faster than the default 6, for a few per cent more bytes.
    write_png((out / view_name(i, "png")).string(), images[i], PngWriteOptions().bit_depth(16).compression_level(3));
    SceneImage image;
    image.file = view_name(i, o.scene_png() ? "png" : "exr");
    image.transfer = Transfer::Linear;
    image.exposure = 1.0;
    image.camera = views[i].camera;
    image.light = views[i].light;
    image.light.intensity = {intensity, intensity, intensity};
    desc.images.push_back(image);
  }
  return desc;
}

// What ground_truth.json records of the capture beyond the materials: layout, atlas, noise, rig.
nlohmann::json capture_record(const SynthOptions& o, const MaterialLayout& layout, const TextureAtlas& atlas,
                              const std::vector<RigView>& views, const std::array<double, 3>& centre, double radius,
                              double intensity) {
  auto area = layout.area_fractions(atlas.position);
  return {{"layout", layout_record(layout, area)},
          {"atlas", {{"covered_texels", atlas.n_p()}, {"overlapping_texels", atlas.overlapping}}},
          {"noise",
           {{"model", "clip(v + sqrt(v / full_well) N + read_noise N, 0, 1)"},
            {"full_well", o.full_well()},
            {"read_noise", o.read_noise()},
            {"seed", o.seed() + 2},
            {"png_bits", 16},
            {"exr_pixel_type", o.exr_pixel_type() == ExrPixelType::Float ? "float32" : "half"}}},
          {"rig", rig_record(o, views, centre, radius, intensity)},
          {"scene_images", o.scene_png() ? "png" : "exr"}};
}

// Wall-clock seconds of synthesise's steps.
struct StepSeconds {
  double prepare = 0, render = 0, noise = 0, write = 0;
};

// SynthResult::summary: what was written, the materials' share of the surface, and the steps' seconds.
nlohmann::json summary_record(const SynthResult& result, const std::vector<SynthMaterial>& materials,
                              const nlohmann::json& capture, const TextureAtlas& atlas, const StepSeconds& seconds) {
  nlohmann::json names = nlohmann::json::array();
  for (const auto& m : materials) names.push_back(m.name());
  return {{"out", result.out},
          {"scene", result.scene},
          {"ground_truth", result.ground_truth},
          {"views", result.views},
          {"materials", names},
          {"material_area_fraction", capture["layout"]["area_fraction"]},
          {"covered_texels", atlas.n_p()},
          {"overlapping_texels", atlas.overlapping},
          {"intensity", result.intensity},
          {"seconds",
           {{"prepare", seconds.prepare},
            {"render", seconds.render},
            {"noise", seconds.noise},
            {"write", seconds.write},
            {"total", result.total_seconds}}}};
}

}  // namespace

SynthResult synthesise(const SynthOptions& o) {
  const auto t0 = Clock::now();
  StepSeconds seconds;
  // 1. Everything that can be wrong with the input, before any file is touched.
  SynthInput in = read_input(o);
  const TextureAtlas& atlas = in.atlas;

  // 2. Layout, rig, render (unit intensity).
  const auto [centre, radius] = bounding_sphere(in.mesh.positions);
  MaterialLayout layout(LayoutOptions()
                            .n_materials(static_cast<int64_t>(in.materials.size()))
                            .cells_per_material(o.cells_per_material())
                            .border_width(o.border_width() * radius)
                            .seed(o.seed()),
                        atlas.position);
  MaterialTexture texture(layout, atlas);
  auto views = make_rig(rig_options(o), centre, radius);
  SynthScene scene(std::move(in.mesh), in.materials, texture);
  seconds.prepare = seconds_since(t0);
  const auto t_render = Clock::now();
  UnitRenders renders = render_views(scene, views, o);
  seconds.render = seconds_since(t_render);

  // 3. One intensity for every view, then the sensor.
  const auto t_noise = Clock::now();
  const double intensity = o.peak() / renders.brightest;
  for (auto& img : renders.images) img.mul_(intensity);
  add_noise(renders.images, o);
  seconds.noise = seconds_since(t_noise);

  // 4. Write: images, ground truth, and scene.json last.
  const auto t_write = Clock::now();
  SceneDescription desc = write_views(o, renders.images, views, intensity);
  const nlohmann::json capture = capture_record(o, layout, atlas, views, centre, radius, intensity);
  desc.ground_truth = write_ground_truth(o.out(), in.materials, texture, atlas, capture);
  const std::string scene_path = (fs::path(o.out()) / "scene.json").string();
  write_scene(desc, scene_path);
  seconds.write = seconds_since(t_write);

  SynthResult result;
  result.out = o.out();
  result.scene = scene_path;
  result.ground_truth = (fs::path(o.out()) / desc.ground_truth).string();
  result.views = static_cast<int64_t>(views.size());
  result.intensity = intensity;
  result.render_seconds = seconds.render;
  result.total_seconds = seconds_since(t0);
  result.summary = summary_record(result, in.materials, capture, atlas, seconds);
  return result;
}

}  // namespace den
