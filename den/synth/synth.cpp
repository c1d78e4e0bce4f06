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

}  // namespace

SynthResult synthesise(const SynthOptions& o) {
  const auto t0 = Clock::now();
  // 1. Everything that can be wrong with the input, before any file is touched.
  check_options(o);
  std::vector<SynthMaterial> materials;
  for (const auto& spec : o.materials()) materials.push_back(SynthMaterial::parse(spec));
  // UVs outside the unit tile repeat: rasterise_atlas and the layout both wrap them.
  TriangleMesh mesh = load_gltf(o.mesh());
  const TextureAtlas atlas = rasterise_atlas(mesh, o.texture_size());
  const int64_t overlapping = atlas.overlapping;
  const int64_t k = static_cast<int64_t>(materials.size());
  TORCH_CHECK(atlas.n_p() >= k * o.cells_per_material(), "den synth: the ", o.texture_size(), "^2 atlas of '",
              o.mesh(), "' covers ", atlas.n_p(), " texels, fewer than the ", k * o.cells_per_material(),
              " layout cells: use a larger texture_size");
  for (const auto& m : materials) (void)material_ground_truth(m);  // throws for an NDF that cannot be normalised

  // 2. Layout, rig, render (unit intensity).
  const auto [centre, radius] = bounding_sphere(mesh.positions);
  MaterialLayout layout(LayoutOptions()
                            .n_materials(k)
                            .cells_per_material(o.cells_per_material())
                            .border_width(o.border_width() * radius)
                            .seed(o.seed()),
                        atlas.position);
  MaterialTexture texture(layout, atlas);
  auto views = make_rig(rig_options(o), centre, radius);
  SynthScene scene(std::move(mesh), materials, texture);
  const double prepare_seconds = seconds_since(t0);
  const auto t_render = Clock::now();
  std::vector<torch::Tensor> images;
  double brightest = 0.0;
  for (const auto& view : views) {
    images.push_back(render_view(scene, view, render_options(o)).radiance);
    brightest = std::max(brightest, images.back().max().item<double>());
  }
  const double render_seconds = seconds_since(t_render);
  TORCH_CHECK(brightest > 0.0, "den synth: no view sees a lit point of '", o.mesh(), "'");

  // 3. One intensity for every view, then the sensor.
  const auto t_noise = Clock::now();
  const double intensity = o.peak() / brightest;
  for (auto& img : images) img.mul_(intensity);
  add_noise(images, o);
  const double noise_seconds = seconds_since(t_noise);

  // 4. Write: images, ground truth, and scene.json last.
  const auto t_write = Clock::now();
  const fs::path out(o.out());
  fs::create_directories(out / "images");
  SceneDescription desc;
  desc.mesh = fs::absolute(o.mesh()).lexically_normal().string();
  const auto exr_options = ExrWriteOptions().pixel_type(o.exr_pixel_type());
  for (size_t i = 0; i < images.size(); ++i) {
    write_exr((out / view_name(i, "exr")).string(), images[i], {"R", "G", "B"}, exr_options);
    // zlib level 3: on these noisy 16-bit images about 3x faster than the default 6, for about 3 % more bytes.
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
  auto area = layout.area_fractions(atlas.position);
  nlohmann::json extra = {
      {"layout", layout_record(layout, area)},
      {"atlas", {{"covered_texels", atlas.n_p()}, {"overlapping_texels", overlapping}}},
      {"noise",
       {{"model", "clip(v + sqrt(v / full_well) N + read_noise N, 0, 1)"},
        {"full_well", o.full_well()},
        {"read_noise", o.read_noise()},
        {"seed", o.seed() + 2},
        {"png_bits", 16},
        {"exr_pixel_type", o.exr_pixel_type() == ExrPixelType::Float ? "float32" : "half"}}},
      {"rig", rig_record(o, views, centre, radius, intensity)},
      {"scene_images", o.scene_png() ? "png" : "exr"}};
  desc.ground_truth = write_ground_truth(o.out(), materials, texture, atlas, extra);
  const std::string scene_path = (out / "scene.json").string();
  write_scene(desc, scene_path);
  const double write_seconds = seconds_since(t_write);

  SynthResult result;
  result.out = o.out();
  result.scene = scene_path;
  result.ground_truth = (out / desc.ground_truth).string();
  result.views = static_cast<int64_t>(views.size());
  result.intensity = intensity;
  result.render_seconds = render_seconds;
  result.total_seconds = seconds_since(t0);
  nlohmann::json names = nlohmann::json::array();
  for (const auto& m : materials) names.push_back(m.name());
  result.summary = {{"out", result.out},
                    {"scene", result.scene},
                    {"ground_truth", result.ground_truth},
                    {"views", result.views},
                    {"materials", names},
                    {"material_area_fraction", extra["layout"]["area_fraction"]},
                    {"covered_texels", atlas.n_p()},
                    {"overlapping_texels", overlapping},
                    {"intensity", intensity},
                    {"seconds",
                     {{"prepare", prepare_seconds},
                      {"render", render_seconds},
                      {"noise", noise_seconds},
                      {"write", write_seconds},
                      {"total", result.total_seconds}}}};
  return result;
}

}  // namespace den
