#include <den/scene/scene_image.h>

#include <den/io/display.h>
#include <den/io/exr.h>
#include <den/io/files.h>
#include <den/io/png.h>

#include <algorithm>
#include <cctype>

namespace den {
namespace {

/// R, G, B planes of an EXR (a grey Y channel is repeated), no saturation (float data has no top code).
SceneImagePixels exr_pixels(const std::string& where, const std::string& path) {
  auto rgb = read_exr(path).rgb(where);
  return {rgb, torch::zeros({rgb.size(0), rgb.size(1)}, torch::kBool)};
}

SceneImagePixels png_pixels(const std::string& where, const std::string& path, Transfer transfer) {
  PngImage png = read_png(path);
  auto px = png.pixels;
  TORCH_CHECK(png.channels() == 1 || png.channels() == 3 || png.channels() == 4, where,
              ": expected a grey, RGB or RGBA PNG, got ", png.channels(), " channels");
  px = png.channels() == 1 ? px.expand({-1, -1, 3}) : px.slice(2, 0, 3);
  // The largest code is where the sensor clipped: the true value may be anything above it.
  auto saturated = (px >= 1.0f).any(2);
  if (transfer == Transfer::Srgb) px = srgb_to_linear(px);
  return {px.contiguous(), saturated};
}

}  // namespace

SceneImagePixels load_scene_image(const SceneDescription& scene, size_t j) {
  TORCH_CHECK(j < scene.images.size(), scene.source, ": image ", j, " out of range");
  const SceneImage& image = scene.images[j];
  const std::string path = scene.resolve(image.file);
  const std::string where = scene.source + ": images[" + std::to_string(j) + "].file (" + path + ")";
  TORCH_CHECK(is_regular_file(path), where, ": the file is missing");
  const std::string ext = lower_extension(path);
  SceneImagePixels px;
  try {
    if (ext == "exr")
      px = exr_pixels(where, path);
    else if (ext == "png")
      px = png_pixels(where, path, image.transfer);
    else
      TORCH_CHECK(false, "expected an .exr or .png file");
  } catch (const c10::Error& e) {
    const std::string msg = e.what_without_backtrace();
    if (msg.rfind(where, 0) == 0) throw;
    TORCH_CHECK(false, where, ": ", msg);
  }
  TORCH_CHECK(px.rgb.size(0) == image.camera.height && px.rgb.size(1) == image.camera.width, where, ": the image is ",
              px.rgb.size(1), " x ", px.rgb.size(0), " pixels; images[", j, "].camera says ", image.camera.width,
              " x ", image.camera.height);
  TORCH_CHECK(torch::isfinite(px.rgb).all().item<bool>(), where, ": holds NaN or Inf pixels (",
              (~torch::isfinite(px.rgb)).sum().item<int64_t>(), " values); expected finite linear values");
  TORCH_CHECK((px.rgb >= 0).all().item<bool>(), where, ": holds negative pixel values; expected linear values >= 0");
  if (image.exposure != 1.0) px.rgb = px.rgb / image.exposure;
  return px;
}

}  // namespace den
