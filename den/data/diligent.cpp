#include <den/data/diligent.h>

#include <den/data/geometry.h>
#include <den/io/files.h>
#include <den/io/mat.h>
#include <den/io/png.h>
#include <den/util/checks.h>

#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>

namespace den {
namespace {

namespace fs = std::filesystem;

void check_options(const DiligentOptions& o) {
  TORCH_CHECK(o.drop_first() >= 0, "DiligentOptions::drop_first must be >= 0, got ", o.drop_first());
  TORCH_CHECK(std::isfinite(o.min_cosine()) && o.min_cosine() >= -1.0 && o.min_cosine() < 1.0,
              "DiligentOptions::min_cosine must be in [-1, 1), got ", o.min_cosine());
  TORCH_CHECK(!std::isnan(o.saturation()) && o.saturation() > 0.0,
              "DiligentOptions::saturation must be > 0 (a fraction of full scale; > 1 disables it), got ",
              o.saturation());
  TORCH_CHECK(o.dtype() == torch::kFloat32 || o.dtype() == torch::kFloat64,
              "DiligentOptions::dtype must be float32 or float64, got ", o.dtype());
  TORCH_CHECK(!o.brdf().colocated(),
              "DiligentOptions::brdf.colocated must be false: DiLiGenT's lights are not at the camera");
}

std::string folder_name(const std::string& folder) {
  auto p = fs::path(folder).lexically_normal();
  std::string name = p.filename().string();
  if (name.empty() || name == ".") name = p.parent_path().filename().string();
  if (name.size() > 3 && name.compare(name.size() - 3, 3, "PNG") == 0) name.resize(name.size() - 3);
  return name;
}

// An image named in filenames.txt must be a file of the folder: a relative path that does not climb out of it
// (DiLiGenT lists bare names such as 001.png). An absolute path or a ".." would read a file elsewhere, and its
// errors would name neither the folder nor the list.
void check_image_name(const TextLine& line, const std::string& names_path) {
  const fs::path name(line.text);
  bool inside = !name.has_root_path() && !name.has_root_name();
  for (const auto& part : name)
    if (part == "..") inside = false;
  TORCH_CHECK(inside, names_path, ": line ", line.number, " names '", line.text,
              "'; expected an image file of the folder (a relative path without '..', such as 001.png)");
}

// [rows, 3] table whose row count must match filenames.txt.
torch::Tensor read_light_table(const std::string& path, int64_t m, const std::string& names_path) {
  auto t = read_numeric_table(path, 3, torch::kFloat64);
  TORCH_CHECK(t.size(0) == m, path, ": ", t.size(0), " rows, but ", names_path, " lists ", m,
              " images; expected one row per image");
  return t;
}

// The images to keep: all rows of filenames.txt minus drop_first and drop_images.
std::vector<int64_t> kept_images(int64_t m_all, const DiligentOptions& o, const std::string& names_path) {
  std::set<int64_t> dropped;
  for (int64_t j = 0; j < std::min(o.drop_first(), m_all); ++j) dropped.insert(j);
  for (int64_t j : o.drop_images()) {
    TORCH_CHECK(j >= 0 && j < m_all, "DiligentOptions::drop_images holds ", j, ", but ", names_path, " lists ",
                m_all, " images; expected indices in [0, ", m_all, ")");
    dropped.insert(j);
  }
  std::vector<int64_t> keep;
  for (int64_t j = 0; j < m_all; ++j)
    if (!dropped.count(j)) keep.push_back(j);
  TORCH_CHECK(!keep.empty(), "DiligentOptions drops all ", m_all, " images of ", names_path,
              " (drop_first = ", o.drop_first(), "); expected at least one image left");
  return keep;
}

// One decoded image's pixels at the points, written into I[:, j, :] and saturated[:, j].
template <typename scalar_t>
void gather_image(const PngImage& img, const std::vector<int64_t>& pixels, int64_t j, int64_t m, double saturation,
                  scalar_t* I, bool* sat) {
  const int64_t C = img.channels();
  const scalar_t* src = img.pixels.data_ptr<scalar_t>();
  const auto limit = static_cast<scalar_t>(saturation);
  const int64_t n_p = static_cast<int64_t>(pixels.size());
  for (int64_t p = 0; p < n_p; ++p) {
    const scalar_t* s = src + pixels[p] * C;
    scalar_t* d = I + (p * m + j) * 3;
    d[0] = s[0];
    d[1] = s[1];
    d[2] = s[2];
    sat[p * m + j] = s[0] >= limit || s[1] >= limit || s[2] >= limit;
  }
}

// The tables (image names, light directions and intensities, one row per image) and the images kept: fills
// light_dirs, diligent.light_intensities, diligent.image_indices and image_names.
void diligent_lights(const std::string& folder, const DiligentOptions& options, Capture& cap) {
  const auto file = [&](const std::string& name) { return (fs::path(folder) / name).string(); };
  const std::string names_path = file("filenames.txt");
  const auto names = read_text_lines(names_path);
  TORCH_CHECK(!names.empty(), names_path, ": the file is empty; expected one image file name per line");
  for (const auto& n : names) check_image_name(n, names_path);
  const auto m_all = static_cast<int64_t>(names.size());
  auto dirs = read_light_table(file("light_directions.txt"), m_all, names_path);
  auto ints = read_light_table(file("light_intensities.txt"), m_all, names_path);
  auto norm = dirs.norm(2, 1);
  // Stated as unit vectors; accept rounding (the files keep 4 decimals) and renormalise, but a vector far
  // from unit length is a wrong column or file.
  auto bad = ((norm - 1.0).abs() > 0.05).nonzero();
  TORCH_CHECK(bad.size(0) == 0, file("light_directions.txt"), ": row ", bad.size(0) ? bad[0][0].item<int64_t>() + 1 : 0,
              " has length ", bad.size(0) ? norm[bad[0][0]].item<double>() : 0.0, "; expected unit vectors");
  dirs = dirs / norm.unsqueeze(1);
  auto nonpos = (ints <= 0).any(1).nonzero();
  TORCH_CHECK(nonpos.size(0) == 0, file("light_intensities.txt"), ": row ",
              nonpos.size(0) ? nonpos[0][0].item<int64_t>() + 1 : 0,
              " has a non-positive intensity; expected RGB intensities > 0");
  const auto keep = kept_images(m_all, options, names_path);
  auto keep_t = torch::tensor(keep, torch::kInt64);
  cap.light_dirs = dirs.index_select(0, keep_t).to(options.dtype());
  cap.diligent.light_intensities = ints.index_select(0, keep_t).to(options.dtype());
  cap.diligent.image_indices = keep;
  for (int64_t j : keep) cap.image_names.push_back(names[j].text);
}

// Mask and normals fix the image size and the points: fills height, width, pixel_index and normals.
void diligent_points(const std::string& folder, const DiligentOptions& options, Capture& cap) {
  const std::string mask_path = (fs::path(folder) / "mask.png").string();
  auto mask_img = read_png(mask_path, torch::kFloat32);
  cap.height = mask_img.height();
  cap.width = mask_img.width();
  const int64_t H = cap.height, W = cap.width;
  auto mask = (mask_img.pixels > 0).any(2);  // [H, W]

  const std::string normal_path = (fs::path(folder) / "Normal_gt.mat").string();
  auto normal_map = read_mat_array(normal_path, "Normal_gt");
  TORCH_CHECK(normal_map.dim() == 3 && normal_map.size(0) == H && normal_map.size(1) == W && normal_map.size(2) == 3,
              normal_path, ": Normal_gt has size ", shape_string(normal_map), "; expected H x W x 3 = [", H, ", ",
              W, ", 3] to match ", mask_path);
  auto finite = torch::isfinite(normal_map).all(2);
  auto length = torch::where(finite, normal_map.norm(2, 2), torch::zeros({H, W}, torch::kFloat64));
  // Outside the object DiLiGenT stores zero normals; 1e-6 separates those from any real (unit) normal.
  auto points = mask & finite & (length > 1e-6);
  cap.pixel_index = points.flatten().nonzero().squeeze(1).contiguous();
  TORCH_CHECK(cap.pixel_index.size(0) > 0, folder, ": no valid point: ", mask_path, " marks ",
              mask.sum().item<int64_t>(), " pixels, none with a finite non-zero normal in ", normal_path);
  auto flat = normal_map.reshape({H * W, 3}).index_select(0, cap.pixel_index);
  cap.normals = (flat / flat.norm(2, 1, true)).to(options.dtype()).contiguous();
}

// The images, decoded in parallel (each PNG is independent; libpng keeps no shared state) and gathered at the
// points: fills obs.I, saturated and bit_depth.
void diligent_images(const std::string& folder, const DiligentOptions& options, Capture& cap) {
  const auto file = [&](const std::string& name) { return (fs::path(folder) / name).string(); };
  const auto dtype = options.dtype();
  const int64_t n_p = cap.pixel_index.size(0), m = static_cast<int64_t>(cap.image_names.size());
  const int64_t H = cap.height, W = cap.width;
  std::vector<int64_t> pixels(cap.pixel_index.data_ptr<int64_t>(), cap.pixel_index.data_ptr<int64_t>() + n_p);
  auto I = torch::empty({n_p, m, 3}, torch::TensorOptions().dtype(dtype));
  auto sat = torch::empty({n_p, m}, torch::kBool);
  std::vector<int> depths(m, 0);
  at::parallel_for(0, m, 1, [&](int64_t begin, int64_t end) {
    for (int64_t j = begin; j < end; ++j) {
      const std::string path = file(cap.image_names[j]);
      auto img = read_png(path, dtype);
      TORCH_CHECK(img.height() == H && img.width() == W, path, ": image is ", img.width(), " x ", img.height(),
                  " (W x H); expected ", W, " x ", H, " like ", file("mask.png"));
      TORCH_CHECK(img.channels() == 3 || img.channels() == 4, path, ": image has ", img.channels(),
                  " channels; expected RGB (3) or RGBA (4)");
      depths[j] = img.bit_depth;
      AT_DISPATCH_FLOATING_TYPES(dtype, "load_diligent", [&] {
        gather_image<scalar_t>(img, pixels, j, m, options.saturation(), I.data_ptr<scalar_t>(),
                               sat.data_ptr<bool>());
      });
    }
  });
  cap.bit_depth = depths[0];
  for (int64_t j = 1; j < m; ++j)
    TORCH_CHECK(depths[j] == depths[0], file(cap.image_names[j]), ": ", depths[j], "-bit image, but ",
                file(cap.image_names[0]), " is ", depths[0], "-bit; expected one bit depth for all images");
  cap.obs.I = I;
  cap.saturated = sat;
}

}  // namespace

Capture load_diligent(const std::string& folder, const DiligentOptions& options) {
  check_options(options);
  {
    std::error_code ec;
    TORCH_CHECK(fs::is_directory(folder, ec), folder, ": not a DiLiGenT folder (no such directory)");
  }
  Capture cap;
  cap.name = folder_name(folder);
  cap.source = folder;
  cap.brdf = options.brdf();
  diligent_lights(folder, options, cap);
  diligent_points(folder, options, cap);
  diligent_images(folder, options, cap);

  // Observations (docs/design.md 2): o = (0, 0, 1) for the orthographic camera.
  const int64_t n_p = cap.pixel_index.size(0), m = cap.light_dirs.size(0);
  auto o = torch::tensor({0.0, 0.0, 1.0}, torch::TensorOptions().dtype(options.dtype()));
  cap.obs.P = cosines_from_directions(cap.normals.unsqueeze(1), cap.light_dirs.unsqueeze(0), o).contiguous();
  cap.obs.L = cap.diligent.light_intensities.unsqueeze(0).expand({n_p, m, 3});
  cap.obs.M = (cap.obs.P.select(2, 0) > options.min_cosine()) & (cap.obs.P.select(2, 1) > 0) & ~cap.saturated;
  validate(cap.obs, folder);
  return cap;
}

}  // namespace den
