#include <den/scene/scene_description.h>

#include <den/io/files.h>
#include <den/io/json_fields.h>

#include <torch/torch.h>

#include <cmath>
#include <filesystem>
#include <fstream>

namespace den {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const std::vector<std::string> kLightTypes = {"point", "directional", "colocated"};
const std::vector<std::string> kTransfers = {"linear", "srgb"};

/// camera_to_world must be rigid: an orthonormal, right-handed rotation (det +1) and last row 0 0 0 1.
void check_rigid(const JsonField& field, const std::array<double, 16>& m) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      double dot = 0;
      for (int k = 0; k < 3; ++k) dot += m[4 * k + r] * m[4 * k + c];
      if (std::abs(dot - (r == c ? 1.0 : 0.0)) > 1e-4)
        field.fail("expected a rigid transform (orthonormal rotation columns, within 1e-4)");
    }
  const double det = m[0] * (m[5] * m[10] - m[6] * m[9]) - m[1] * (m[4] * m[10] - m[6] * m[8]) +
                     m[2] * (m[4] * m[9] - m[5] * m[8]);
  if (det < 0) field.fail("expected a rotation (determinant +1), got a reflection");
  if (m[12] != 0 || m[13] != 0 || m[14] != 0 || m[15] != 1) field.fail("expected the last row 0 0 0 1");
}

PinholeCamera read_camera(const JsonField& f) {
  PinholeCamera cam;
  cam.width = f["width"].integer(1);
  cam.height = f["height"].integer(1);
  cam.fx = f["fx"].positive();
  cam.fy = f["fy"].positive();
  cam.cx = f["cx"].number();
  cam.cy = f["cy"].number();
  const auto m = f["camera_to_world"].numbers(16);
  std::copy(m.begin(), m.end(), cam.camera_to_world.begin());
  check_rigid(f["camera_to_world"], cam.camera_to_world);
  return cam;
}

std::array<double, 3> read_intensity(const JsonField& f) {
  const auto v = f.vec3();
  for (double x : v)
    if (x < 0) f.fail("expected non-negative RGB values");
  if (v[0] + v[1] + v[2] <= 0) f.fail("expected a light that emits (all three values are 0)");
  return v;
}

SceneLight read_light(const JsonField& f) {
  SceneLight light;
  light.type = static_cast<LightType>(f["type"].choice(kLightTypes));
  if (light.type == LightType::Point) light.position = f["position"].vec3();
  if (light.type == LightType::Directional) {
    light.direction = f["direction"].vec3();
    const double n = std::sqrt(light.direction[0] * light.direction[0] + light.direction[1] * light.direction[1] +
                               light.direction[2] * light.direction[2]);
    if (n < 1e-12) f["direction"].fail("expected a non-zero direction");
    for (auto& d : light.direction) d /= n;
  }
  light.intensity = read_intensity(f["intensity"]);
  return light;
}

SceneImage read_image(const JsonField& f) {
  SceneImage image;
  image.file = f["file"].string();
  if (image.file.empty()) f["file"].fail("expected a file name, got an empty string");
  if (f.has("transfer")) image.transfer = static_cast<Transfer>(f["transfer"].choice(kTransfers));
  if (f.has("exposure")) image.exposure = f["exposure"].positive();
  image.camera = read_camera(f["camera"]);
  image.light = read_light(f["light"]);
  return image;
}

json light_json(const SceneLight& light) {
  json j = {{"type", kLightTypes[static_cast<size_t>(light.type)]}, {"intensity", light.intensity}};
  if (light.type == LightType::Point) j["position"] = light.position;
  if (light.type == LightType::Directional) j["direction"] = light.direction;
  return j;
}

json image_json(const SceneImage& image) {
  const auto& c = image.camera;
  return {{"file", image.file},
          {"transfer", kTransfers[static_cast<size_t>(image.transfer)]},
          {"exposure", image.exposure},
          {"camera",
           {{"width", c.width}, {"height", c.height}, {"fx", c.fx}, {"fy", c.fy}, {"cx", c.cx}, {"cy", c.cy},
            {"camera_to_world", c.camera_to_world}}},
          {"light", light_json(image.light)}};
}

}  // namespace

std::string SceneDescription::resolve(const std::string& path) const {
  if (path.empty() || fs::path(path).is_absolute() || folder.empty()) return path;
  return (fs::path(folder) / path).lexically_normal().string();
}

SceneDescription read_scene(const std::string& path) {
  const json doc = JsonField::parse_file(path);
  const JsonField root(doc, path, "");
  if (!doc.is_object()) root.fail("expected a JSON object with \"mesh\" and \"images\"");
  if (root.has("format") && root["format"].string() != "den-scene")
    root["format"].fail("expected \"den-scene\"");
  if (root.has("version") && root["version"].integer(1) != 1) root["version"].fail("expected version 1");
  SceneDescription scene;
  scene.source = path;
  scene.folder = fs::path(path).parent_path().string();
  scene.mesh = root["mesh"].string();
  if (scene.mesh.empty()) root["mesh"].fail("expected a .gltf or .glb path, got an empty string");
  const JsonField images = root["images"];
  if (images.size() == 0) images.fail("expected at least one image");
  for (size_t i = 0; i < images.size(); ++i) scene.images.push_back(read_image(images[i]));
  if (root.has("ground_truth")) scene.ground_truth = root["ground_truth"].string();
  return scene;
}

std::vector<SceneLight> read_lights(const std::string& path) {
  const json doc = JsonField::parse_file(path);
  const JsonField root(doc, path, "");
  std::vector<SceneLight> lights;
  if (doc.is_array()) {
    if (root.size() == 0) root.fail("expected at least one light");
    for (size_t i = 0; i < root.size(); ++i) lights.push_back(read_light(root[i]));
  } else if (doc.is_object()) {
    lights.push_back(read_light(root.has("light") ? root["light"] : root));
  } else {
    root.fail("expected a light object ({\"type\": ..., \"intensity\": ...}) or an array of them");
  }
  return lights;
}

PinholeCamera read_camera_file(const std::string& path) {
  const json doc = JsonField::parse_file(path);
  const JsonField root(doc, path, "");
  if (!doc.is_object()) root.fail("expected a camera object (width, height, fx, fy, cx, cy, camera_to_world)");
  return read_camera(root.has("camera") ? root["camera"] : root);
}

void write_scene(const SceneDescription& scene, const std::string& path) {
  json images = json::array();
  for (const auto& image : scene.images) images.push_back(image_json(image));
  json doc = {{"format", "den-scene"}, {"version", 1}, {"mesh", scene.mesh}, {"images", images}};
  if (!scene.ground_truth.empty()) doc["ground_truth"] = scene.ground_truth;
  write_file_atomically(path, doc.dump(1) + "\n");
}

}  // namespace den
