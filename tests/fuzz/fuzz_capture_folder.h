#pragma once
// A tiny valid DiLiGenT folder (8 images of 4 x 4 pixels, a sphere-like normal map), written once per harness
// process: the fuzz_diligent and fuzz_saved_model harnesses replace one of its files with the fuzzer's bytes.
#include "fuzz_support.h"

#include <den/io/mat.h>
#include <den/io/png.h>

#include <torch/torch.h>

#include <cmath>
#include <fstream>

namespace den::fuzz {

inline std::filesystem::path tiny_diligent_folder() {
  const auto dir = scratch() / "tinyPNG";
  std::filesystem::create_directories(dir);
  const int64_t h = 4, w = 4, m = 8;
  auto yy = torch::linspace(0.6, -0.6, h, torch::kFloat64).view({h, 1}).expand({h, w});
  auto xx = torch::linspace(-0.6, 0.6, w, torch::kFloat64).view({1, w}).expand({h, w});
  auto zz = (1 - xx * xx - yy * yy).sqrt();
  auto normals = torch::stack({xx, yy, zz}, 2).contiguous();
  write_mat_arrays((dir / "Normal_gt.mat").string(), {{"Normal_gt", normals}});
  write_png((dir / "mask.png").string(), torch::ones({h, w, 1}));
  std::ofstream names(dir / "filenames.txt"), dirs(dir / "light_directions.txt"),
      intensities(dir / "light_intensities.txt");
  for (int64_t j = 0; j < m; ++j) {
    const double a = 2 * M_PI * j / m;
    const double lx = 0.5 * std::cos(a), ly = 0.5 * std::sin(a), lz = std::sqrt(1 - 0.25);
    auto cosine = (normals.select(2, 0) * lx + normals.select(2, 1) * ly + normals.select(2, 2) * lz).clamp_min(0);
    auto image = (0.6 * cosine).unsqueeze(2).expand({h, w, 3}).contiguous();
    const std::string name = "img" + std::to_string(j) + ".png";
    write_png((dir / name).string(), image);
    names << name << "\n";
    dirs << lx << " " << ly << " " << lz << "\n";
    intensities << "1 1 1\n";
  }
  return dir;
}

}  // namespace den::fuzz
