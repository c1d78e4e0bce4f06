#pragma once
// A calibrated capture of a mesh as a JSON file (`scene.json`, schema in docs/formats.md): the mesh, and per image the
// photograph, a pinhole camera and the light. den synth writes it; den fit --data scene.json reads it.
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace den {

/// Pinhole camera, OpenCV convention: camera x right, y down, z forward (the viewing direction); a camera point
/// (x, y, z), z > 0, projects to pixel coordinates (fx x / z + cx, fy y / z + cy), with (0, 0) the top-left corner
/// of the top-left pixel (so pixel (r, c) has its centre at (c + 0.5, r + 0.5)). Units: pixels for the
/// intrinsics, the mesh's units (glTF: metres) for positions.
struct PinholeCamera {
  int64_t width = 0, height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  /// Camera-to-world rigid transform, row-major 4 x 4 (last row 0 0 0 1): column 3 is the camera centre.
  std::array<double, 16> camera_to_world{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};

  std::array<double, 3> centre() const { return {camera_to_world[3], camera_to_world[7], camera_to_world[11]}; }
};

enum class LightType { Point, Directional, Colocated };

/// The image's one light. Point: at `position` (world), irradiance intensity / r^2 (intensity RGB, per
/// steradian). Directional: from `direction` (world, unit, pointing from the surface towards the light),
/// irradiance `intensity`. Colocated: a point light at the camera centre, intensity / r^2.
struct SceneLight {
  LightType type = LightType::Colocated;
  std::array<double, 3> position{0, 0, 0};
  std::array<double, 3> direction{0, 0, 1};
  std::array<double, 3> intensity{1, 1, 1};
};

/// How an image's values map to linear radiance: EXR is always linear; PNG is "linear" or "srgb" (the sRGB
/// transfer curve is inverted on load). The linear value is then divided by `exposure`.
enum class Transfer { Linear, Srgb };

struct SceneImage {
  std::string file;        ///< path as written in the JSON (relative paths are against the JSON's folder)
  Transfer transfer = Transfer::Linear;
  double exposure = 1.0;   ///< linear value = decoded value / exposure
  PinholeCamera camera;
  SceneLight light;
};

struct SceneDescription {
  std::string mesh;                  ///< .gltf or .glb path (relative to the JSON's folder)
  std::vector<SceneImage> images;
  std::string ground_truth;          ///< optional: den synth's ground-truth JSON ("" if none)
  std::string folder;                ///< the JSON's folder (set by read_scene; relative paths resolve here)
  std::string source;                ///< the JSON file (set by read_scene)

  /// `path` resolved against folder (absolute paths unchanged).
  std::string resolve(const std::string& path) const;
};

/// Read and check scene.json: every field's type and range (finite numbers, positive focal lengths and sizes, a
/// rigid camera_to_world, a known light type and transfer, a non-empty image list). Throws c10::Error naming the
/// file and the field, e.g. "scene.json: images[3].camera.fx: expected a positive number, got 0".
SceneDescription read_scene(const std::string& path);

/// Lights from a JSON file: one light object as in scene.json's images[j].light (or an object {"light": ...}), or
/// an array of them. Checked as read_scene checks them; errors name the file and field.
std::vector<SceneLight> read_lights(const std::string& path);

/// A camera from a JSON file: an object as scene.json's images[j].camera (or {"camera": ...}).
PinholeCamera read_camera_file(const std::string& path);

/// Write `scene` as scene.json at `path` (atomically: a temporary, then a rename). Paths are written as given.
void write_scene(const SceneDescription& scene, const std::string& path);

}  // namespace den
