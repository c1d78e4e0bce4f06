// scene.json and the light and camera JSON files of den relight (den/scene/scene_description.h). ../shared has
// no scene.json: the harness writes valid ones (point, directional and co-located lights) as seeds at start.
#include "fuzz_support.h"

#include <den/scene/scene_description.h>

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
  den::SceneDescription scene;
  scene.mesh = "mesh.glb";
  scene.ground_truth = "truth.json";
  for (int k = 0; k < 3; ++k) {
    den::SceneImage image;
    image.file = "image" + std::to_string(k) + (k == 1 ? ".exr" : ".png");
    image.transfer = k == 2 ? den::Transfer::Srgb : den::Transfer::Linear;
    image.exposure = 1.0 + k;
    image.camera.width = 64;
    image.camera.height = 48;
    image.camera.fx = image.camera.fy = 80;
    image.camera.cx = 32;
    image.camera.cy = 24;
    image.camera.camera_to_world[11] = -3.0 - k;
    image.light.type = static_cast<den::LightType>(k);
    image.light.position = {1.0, 2.0, -3.0};
    image.light.direction = {0.0, 0.6, 0.8};
    scene.images.push_back(image);
  }
  const auto seed = den::fuzz::scratch() / "seed.json";
  den::write_scene(scene, seed.string());
  den::fuzz::write_seed(*argc, *argv, "seed-scene.json", den::fuzz::read_bytes(seed));
  den::fuzz::write_seed(*argc, *argv, "seed-lights.json",
                        R"([{"type": "point", "position": [0, 1, 2], "intensity": [1, 1, 1]},)"
                        R"( {"type": "directional", "direction": [0, 0, 1], "intensity": [2, 2, 2]}])");
  den::fuzz::write_seed(*argc, *argv, "seed-camera.json",
                        R"({"camera": {"width": 32, "height": 16, "fx": 20, "fy": 20, "cx": 16, "cy": 8,)"
                        R"( "camera_to_world": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, -2, 0, 0, 0, 1]}})");
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = den::fuzz::scratch() / "scene.json";
  den::fuzz::write_bytes(path, data, size);
  den::fuzz::expect_clean(path, [&] { den::read_scene(path.string()); });
  den::fuzz::expect_clean(path, [&] { den::read_lights(path.string()); });
  den::fuzz::expect_clean(path, [&] { den::read_camera_file(path.string()); });
  return 0;
}
