#include <den/train/app/relight.h>

#include <den/io/display.h>
#include <den/io/exr.h>
#include <den/io/png.h>
#include <den/modules/loss.h>
#include <den/train/app/outputs.h>
#include <den/train/app/relight_scene.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

namespace den {
namespace fs = std::filesystem;
namespace {

std::string numbered(const char* prefix, int64_t k) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%s%03lld", prefix, static_cast<long long>(k));
  return buffer;
}

nlohmann::json light_json(const SceneLight& l) {
  static const char* kTypes[] = {"point", "directional", "colocated"};
  nlohmann::json j = {{"type", kTypes[static_cast<int>(l.type)]}, {"intensity", l.intensity}};
  if (l.type == LightType::Point) j["position"] = l.position;
  if (l.type == LightType::Directional) j["direction"] = l.direction;
  return j;
}

/// Create `out` and make sure a file can be written there, before anything is rendered.
void check_writable(const fs::path& out) {
  std::error_code ec;
  fs::create_directories(out, ec);
  TORCH_CHECK(!ec && fs::is_directory(out), "den relight: cannot create the output folder ", out.string(), ": ",
              ec ? ec.message() : "it is not a folder");
  const auto probe = out / ".den-relight-write-test";
  { std::ofstream f(probe); TORCH_CHECK(f.good(), "den relight: the output folder ", out.string(), " is not writable"); }
  fs::remove(probe, ec);
}

/// What run_relight renders, before it renders anything: inputs read and checked.
struct Plan {
  std::vector<RelightShot> shots;
  std::vector<int64_t> reference;  ///< per shot: the capture image it is compared with, or -1
  std::vector<bool> turntable;
};

Plan plan_shots(const RelightOptions& o, const SavedModel& saved, const RelightScene& scene,
                const std::vector<SceneLight>& lights, const EnvironmentMap* map,
                const std::optional<PinholeCamera>& camera) {
  std::vector<int64_t> views;
  if (o.held_out()) views = saved.capture.split.test;
  if (o.view() >= 0) views.push_back(o.view());
  TORCH_CHECK(!(o.held_out() && views.empty()), "den relight: --held-out: the fit in ", saved.dir, " holds out no image");
  TORCH_CHECK(!views.empty() || !lights.empty() || map, "den relight: nothing to render: give --view K, --held-out, ",
              "--light JSON or --envmap FILE");
  TORCH_CHECK(!scene.is_mesh() || !views.empty() || camera, "den relight: a mesh capture needs a camera: --view K ",
              "(the capture's camera K) or --camera JSON");
  Plan p;
  auto add = [&](RelightShot s, int64_t reference) {
    if (camera) s.camera = camera;
    p.shots.push_back(std::move(s));
    p.reference.push_back(reference);
    p.turntable.push_back(false);
  };
  auto lighting = [&](RelightShot base, const std::string& name, int64_t own_light_view) {
    if (lights.empty() && !map) {
      base.name = name;
      base.light = scene.view_light(own_light_view);
      // The photograph is the reference only for its own camera.
      add(base, camera ? -1 : own_light_view);
      return;
    }
    for (size_t k = 0; k < lights.size(); ++k) {
      auto s = base;
      s.name = lights.size() == 1 ? name + "_light" : numbered((name + "_light").c_str(), static_cast<int64_t>(k));
      s.light = lights[k];
      add(s, -1);
    }
    if (map) {
      auto s = base;
      s.name = name + "_envmap";
      s.envmap = map;
      add(s, -1);
    }
  };
  for (auto v : views) {
    TORCH_CHECK(v >= 0 && v < scene.n_images(), "den relight: --view ", v, " is not an image of the capture (0 to ",
                scene.n_images() - 1, ")");
    RelightShot s;
    s.view = v;
    lighting(s, numbered("view_", v), v);
  }
  if (views.empty()) lighting(RelightShot(), "relit", -1);
  const auto first = p.shots.front();
  for (int64_t k = 0; k < o.turntable(); ++k) {
    auto s = first;
    s.name = numbered("turntable/frame_", k);
    s.rotation = 2.0 * M_PI * static_cast<double>(k) / static_cast<double>(o.turntable());
    p.shots.push_back(s);
    p.reference.push_back(-1);
    p.turntable.push_back(true);
  }
  return p;
}

/// The inputs besides the model: an environment map, lights and a camera, each if given; read and checked
/// before the (long) loading and rendering, with the options and the output folder.
struct RelightInputs {
  std::optional<EnvironmentMap> map;
  std::vector<SceneLight> lights;
  std::optional<PinholeCamera> camera;
};

RelightInputs read_inputs(const RelightOptions& o) {
  TORCH_CHECK(!o.model().empty(), "den relight: --model DIR is required");
  TORCH_CHECK(!o.out().empty(), "den relight: --out DIR is required");
  TORCH_CHECK(o.turntable() >= 0 && o.turntable() <= 3600, "den relight: --turntable expected 0 to 3600 frames, got ",
              o.turntable());
  check_render_options(o.render());
  RelightInputs in;
  if (!o.envmap().empty()) in.map = EnvironmentMap::read(o.envmap());
  if (!o.light().empty()) in.lights = read_lights(o.light());
  if (!o.camera().empty()) in.camera = read_camera_file(o.camera());
  check_writable(o.out());
  return in;
}

/// The reference photographs of the shots that have one (undefined elsewhere) and the run's one exposure: from
/// those photographs if there are any, else from the renders.
struct Exposure {
  std::vector<torch::Tensor> photos, valid;  ///< per shot: the photograph and where it is valid
  double exposure = 1.0;
  bool from_photos = false;
};

Exposure choose_exposure(const Plan& plan, const std::vector<RelitImage>& images, const RelightScene& scene) {
  Exposure x;
  x.photos.resize(plan.shots.size());
  x.valid.resize(plan.shots.size());
  std::vector<torch::Tensor> exposure_set;
  for (size_t i = 0; i < plan.shots.size(); ++i)
    if (plan.reference[i] >= 0) {
      std::tie(x.photos[i], x.valid[i]) = scene.photo(plan.reference[i]);
      TORCH_CHECK(x.photos[i].sizes() == images[i].radiance.sizes(), "den relight: the photograph of image ",
                  plan.reference[i], " is ", x.photos[i].sizes(), "; the render is ", images[i].radiance.sizes());
      exposure_set.push_back(x.photos[i] * images[i].mask.unsqueeze(2));
    }
  x.from_photos = !exposure_set.empty();
  if (!x.from_photos)
    for (size_t i = 0; i < plan.shots.size(); ++i)
      if (!plan.turntable[i]) exposure_set.push_back(images[i].radiance);
  x.exposure = display_exposure(exposure_set);
  return x;
}

/// Running sums of the squared error against the photographs over all shots, and its count of values.
struct ErrorSums {
  double sse = 0, count = 0;
};

/// Shot i's render against its reference photograph `view`: PSNR over every valid pixel it covers, and over the
/// pixels den fit scored (like for like with fit_psnr_db), into the shot's record j; adds to the run's sums.
void compare_to_photo(const RelitImage& image, const torch::Tensor& photo, const torch::Tensor& valid, int64_t view,
                      const RelightScene& scene, const SavedModel& saved, nlohmann::json& j, ErrorSums& sums) {
  const auto m = (image.mask & valid).unsqueeze(2).to(torch::kFloat64);
  const auto squared = (image.radiance.to(torch::kFloat64) - photo.to(torch::kFloat64)).square();
  const double e = (squared * m).sum().item<double>();
  const double n = 3.0 * m.sum().item<double>();
  sums.sse += e;
  sums.count += n;
  j["psnr_db"] = n > 0 ? nlohmann::json(psnr_from_mse(e / n)) : nlohmann::json();
  j["pixels"] = static_cast<int64_t>(n / 3);
  // Like for like with fit_psnr_db: only pixels on surface den fit scored in this image.
  const auto mo = ((m.squeeze(2) > 0) & scene.observed_pixels(view)).unsqueeze(2).to(torch::kFloat64);
  const double eo = (squared * mo).sum().item<double>();
  const double no = 3.0 * mo.sum().item<double>();
  j["psnr_observed_db"] = no > 0 ? nlohmann::json(psnr_from_mse(eo / no)) : nlohmann::json();
  j["observed_pixels"] = static_cast<int64_t>(no / 3);
  j["fit_psnr_db"] = scene.fit_psnr_db(view);
  j["held_out"] = saved.capture.split.held_out(view);
}

/// Write every shot under `out` (its turntable/ folder made already; PNG; besides, off the turntable, the EXR and the photograph's PNG) and fill
/// summary's "images" and "psnr_db"; returns the files written.
nlohmann::json write_shots(const fs::path& out, const Plan& plan, const std::vector<RelitImage>& images,
                           const Exposure& x, const RelightScene& scene, const SavedModel& saved,
                           nlohmann::json& summary) {
  nlohmann::json files = nlohmann::json::array(), list = nlohmann::json::array();
  ErrorSums sums;
  for (size_t i = 0; i < plan.shots.size(); ++i) {
    const auto& s = plan.shots[i];
    const auto base = (out / s.name).string();
    write_png(base + ".png", to_display(images[i].radiance, x.exposure));
    files.push_back(s.name + ".png");
    if (plan.turntable[i]) continue;
    write_exr(base + ".exr", images[i].radiance, {"R", "G", "B"});
    files.push_back(s.name + ".exr");
    nlohmann::json j = {{"name", s.name}, {"exr", s.name + ".exr"}, {"png", s.name + ".png"}};
    if (s.view >= 0) j["view"] = s.view;
    if (s.light) j["light"] = light_json(*s.light);
    if (s.envmap) j["envmap"] = s.envmap->source();
    if (plan.reference[i] >= 0) {
      compare_to_photo(images[i], x.photos[i], x.valid[i], plan.reference[i], scene, saved, j, sums);
      write_png(base + "_photo.png", to_display(x.photos[i], x.exposure));
      files.push_back(s.name + "_photo.png");
      j["photo_png"] = s.name + "_photo.png";
    }
    list.push_back(j);
  }
  summary["images"] = list;
  summary["psnr_db"] = sums.count > 0 ? nlohmann::json(psnr_from_mse(sums.sse / sums.count)) : nlohmann::json();
  return files;
}

/// The summary's records of how the images were made: tone map, render settings, extrapolation, filled texels.
void record_rendering(const RelightOptions& o, const Exposure& x, const RelightScene& scene, nlohmann::json& summary) {
  summary["turntable_frames"] = o.turntable();
  summary["tone_map"] = {
      {"png", "display-referred: srgb(clamp(exposure * linear, 0, 1)), IEC 61966-2-1; the EXRs are linear"},
      {"exposure", x.exposure},
      {"exposure_rule", x.from_photos
                            ? "1 / the 99.5th percentile of the reference photos' brightest channel over the object"
                            : "1 / the 99.5th percentile of the renders' brightest channel (pixels above 0)"}};
  summary["render"] = {{"samples_per_pixel", o.render().samples_per_pixel()}, {"spp", o.render().spp()},
                       {"seed", o.render().seed()}};
  summary["extrapolated"] = scene.extrapolated();
  if (scene.extrapolated())
    summary["note"] = "a co-located fit relit off its axis: its tables are evaluated by the general model with "
                      "Fresnel off (F0 folded into the NDF), which the capture never tested";
  if (scene.is_mesh()) summary["filled_texels"] = scene.filled_texels();
}

}  // namespace

nlohmann::json run_relight(const RelightOptions& o) {
  const auto start = std::chrono::steady_clock::now();
  const RelightInputs in = read_inputs(o);
  const fs::path out = o.out();

  const auto saved = load_saved_model(o.model(), o.data());
  const RelightScene scene(saved);
  const auto plan = plan_shots(o, saved, scene, in.lights, in.map ? &*in.map : nullptr, in.camera);
  TORCH_CHECK(!in.camera || scene.is_mesh(), "den relight: --camera applies to mesh captures; ", saved.data,
              " is a normal map seen by its fixed orthographic camera");

  std::vector<RelitImage> images;
  for (const auto& s : plan.shots) images.push_back(scene.render(s, o.render()));
  const double render_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const Exposure exposure = choose_exposure(plan, images, scene);

  nlohmann::json summary = {{"model", o.model()}, {"data", saved.data}, {"method", saved.fit->method()},
                            {"kind", scene.is_mesh() ? "mesh" : "normal_map"}};
  if (o.turntable() > 0) fs::create_directories(out / "turntable");
  nlohmann::json files = write_shots(out, plan, images, exposure, scene, saved, summary);
  record_rendering(o, exposure, scene, summary);
  summary["render_seconds"] = render_seconds;
  files.push_back("relight.json");
  summary["files"] = files;
  summary["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  write_text(out / "relight.json", summary.dump(1));
  return summary;
}

}  // namespace den
