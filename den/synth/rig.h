#pragma once
// Cameras and lights of a synthetic capture: n views around a mesh's bounding sphere (centre c, radius R), each
// a pinhole camera (den::PinholeCamera, OpenCV convention: x right, y down, z forward) at distance
// d = distance * R from c looking at c, with one light:
//   - colocated: a point light at the camera centre (a flash);
//   - point: a point light at the same distance d from c, in the direction of the camera rotated by
//     light_angle_deg about an axis perpendicular to it (seeded, one per view).
// Layouts of the view directions (world +y is up, as in glTF):
//   - sphere: a Fibonacci spiral of n equal-area directions over the cap of elevations >= min_elevation_deg
//     (-90: the whole sphere);
//   - turntable: `rings` rings at elevations evenly spaced in [min_elevation_deg, max_elevation_deg], the
//     views split as evenly as possible between them (the first rings take the remainder), each ring's
//     azimuths evenly spaced and offset by half a step from the ring below.
// Intrinsics: a square image_size x image_size image, principal point at the centre, focal length such that the
// bounding sphere's silhouette fills `fill` of the half-width.
#include <den/scene/scene_description.h>

#include <torch/torch.h>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace den {

enum class RigLayout { Sphere, Turntable };
enum class RigLights { Colocated, Point };

/// "sphere" / "turntable" and "colocated" / "point"; throws c10::Error naming the value and the choices.
RigLayout parse_rig_layout(const std::string& name);
RigLights parse_rig_lights(const std::string& name);
const char* rig_layout_name(RigLayout layout);
const char* rig_lights_name(RigLights lights);

struct RigOptions {
  RigOptions() = default;
  TORCH_ARG(RigLayout, layout) = RigLayout::Sphere;
  TORCH_ARG(RigLights, lights) = RigLights::Colocated;
  TORCH_ARG(int64_t, views) = 64;        ///< >= 1
  TORCH_ARG(int64_t, image_size) = 512;  ///< pixels, >= 1
  /// Camera (and light) distance from the bounding sphere's centre, in bounding radii, > 1.
  TORCH_ARG(double, distance) = 3.0;
  /// Fraction of the image half-width the bounding sphere's silhouette spans, in (0, 1].
  TORCH_ARG(double, fill) = 0.95;
  /// Lowest view elevation above the bounding sphere's equator, degrees, in [-90, 90).
  TORCH_ARG(double, min_elevation_deg) = -15.0;
  /// Turntable: highest ring's elevation, degrees, in [min_elevation_deg, 90).
  TORCH_ARG(double, max_elevation_deg) = 60.0;
  /// Turntable: number of rings, >= 1 (at most `views` are used).
  TORCH_ARG(int64_t, rings) = 3;
  /// Point lights: angle between the light's and the camera's direction from the centre, degrees, in (0, 90).
  TORCH_ARG(double, light_angle_deg) = 30.0;
  /// Seeds the point lights' rotation axes.
  TORCH_ARG(uint64_t, seed) = 0;
};

/// Check every field's range; throws c10::Error naming the field.
void check_rig_options(const RigOptions& options);

/// One view: its camera and light (intensity left at 1; den synth sets the capture's intensity).
struct RigView {
  PinholeCamera camera;
  SceneLight light;
};

/// The views of `options` around the sphere (centre, radius > 0).
std::vector<RigView> make_rig(const RigOptions& options, const std::array<double, 3>& centre, double radius);

/// A camera at `eye` looking at `target` with world up +y (+z instead when the view is within about 2.6 degrees
/// of vertical, where +y is degenerate), width x height pixels, focal length `focal` pixels, principal point
/// at the image centre.
PinholeCamera look_at_camera(const std::array<double, 3>& eye, const std::array<double, 3>& target, int64_t width,
                             int64_t height, double focal);

/// Bounding sphere of a point set [n, 3]: the centre of the axis-aligned bounds and the largest distance of a
/// point from it.
std::pair<std::array<double, 3>, double> bounding_sphere(const torch::Tensor& positions);

}  // namespace den
