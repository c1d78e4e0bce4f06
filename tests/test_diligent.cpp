// The DiLiGenT loader (den/data/diligent.h): a tiny synthetic folder written with den's own PNG and MAT
// writers (exact values, orientation, masks, drops, and one error per malformed file), then the real data in
// ../shared when it is present (shapes, ranges, normal orientation, Lambertian agreement, 8-bit vs 16-bit).
#include <gtest/gtest.h>

#include "test_support.h"

#include <den/data/diligent.h>
#include <den/io/mat.h>
#include <den/io/png.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iomanip>
#include <iostream>
#include <sstream>
#include <unistd.h>

namespace {
namespace fs = std::filesystem;

// ---------------------------------------------------------------------------------------------------------
// A tiny synthetic folder in the DiLiGenT layout.

using TempDir = den::test::TempDir;
using den::test::write_text;

constexpr int64_t kH = 6, kW = 5, kM = 4;

// Normal_gt(r, c) for the tiny folder: a tilted but distinct normal at every pixel, zero at (0, 0) (inside
// the mask: not a point) so that the validity test is exercised.
torch::Tensor tiny_normals() {
  auto r = torch::arange(kH, torch::kFloat64).view({kH, 1}).expand({kH, kW});
  auto c = torch::arange(kW, torch::kFloat64).view({1, kW}).expand({kH, kW});
  auto n = torch::stack({(c - 2) * 0.2, (2 - r) * 0.15, torch::ones({kH, kW}, torch::kFloat64)}, 2);
  n = n / n.norm(2, 2, true);
  n[0][0] = torch::zeros({3}, torch::kFloat64);
  return n.contiguous();
}

// Mask: everything but the last column.
torch::Tensor tiny_mask() {
  auto m = torch::ones({kH, kW, 3}, torch::kFloat64);
  m.select(1, kW - 1).zero_();
  return m;
}

torch::Tensor tiny_dirs() {
  auto d = torch::tensor({0.0, 0.0, 1.0, 0.5, 0.0, 0.8660254, 0.0, -0.6, 0.8, -0.9, 0.1, -0.4}, torch::kFloat64)
               .view({kM, 3});
  return d / d.norm(2, 1, true);
}

torch::Tensor tiny_intensities() {
  return torch::tensor({1.0, 1.1, 1.2, 2.0, 2.1, 2.2, 0.5, 0.6, 0.7, 1.5, 1.5, 1.5}, torch::kFloat64).view({kM, 3});
}

// Image j: a distinct value per pixel, channel and image; pixel (1, 1) of image 2 is saturated in green.
torch::Tensor tiny_image(int64_t j) {
  auto idx = torch::arange(kH * kW * 3, torch::kFloat64).view({kH, kW, 3});
  auto img = (idx * 2 + j * 7) / 255.0;
  img = torch::fmod(img * 255.0, 240.0) / 255.0;
  if (j == 2) img[1][1][1] = 1.0;
  return img.contiguous();
}

std::string table(const torch::Tensor& t) {
  std::ostringstream os;
  os << std::setprecision(10);
  for (int64_t i = 0; i < t.size(0); ++i) {
    for (int64_t k = 0; k < t.size(1); ++k) os << (k ? " " : "") << t[i][k].item<double>();
    os << "\n";
  }
  return os.str();
}

std::string image_name(int64_t j) { return "img_" + std::to_string(j) + ".png"; }

void write_tiny_folder(const TempDir& dir, int bits = 8) {
  std::string names;
  for (int64_t j = 0; j < kM; ++j) {
    names += image_name(j) + "\n";
    den::write_png(dir.file(image_name(j)), tiny_image(j), den::PngWriteOptions().bit_depth(bits));
  }
  write_text(dir.file("filenames.txt"), names);
  write_text(dir.file("light_directions.txt"), table(tiny_dirs()));
  write_text(dir.file("light_intensities.txt"), table(tiny_intensities()));
  den::write_png(dir.file("mask.png"), tiny_mask());
  den::write_mat_arrays(dir.file("Normal_gt.mat"), {{"Normal_gt", tiny_normals()}});
}

TEST(DiligentSynthetic, TinyFolderLoadsExactly) {
  TempDir dir;
  write_tiny_folder(dir);
  auto cap = den::load_diligent(dir.path.string(), den::DiligentOptions().dtype(torch::kFloat64));
  const int64_t n_p = kH * (kW - 1) - 1;  // mask minus the last column, minus the zero normal at (0, 0)
  EXPECT_EQ(cap.height, kH);
  EXPECT_EQ(cap.width, kW);
  EXPECT_EQ(cap.bit_depth, 8);
  ASSERT_EQ(cap.obs.n_p(), n_p);
  EXPECT_EQ(cap.obs.m(), kM);
  EXPECT_EQ(cap.obs.P.sizes().vec(), (std::vector<int64_t>{n_p, kM, 4}));
  EXPECT_EQ(cap.obs.L.sizes().vec(), (std::vector<int64_t>{n_p, kM, 3}));
  EXPECT_EQ(cap.obs.M.sizes().vec(), (std::vector<int64_t>{n_p, kM}));
  EXPECT_EQ(cap.image_names, (std::vector<std::string>{image_name(0), image_name(1), image_name(2), image_name(3)}));
  EXPECT_EQ(cap.name, cap.name.empty() ? "" : dir.path.filename().string());
  auto normals = tiny_normals().view({kH * kW, 3});
  for (int64_t p = 0; p < n_p; ++p) {
    const int64_t pix = cap.pixel_index[p].item<int64_t>();
    const int64_t r = pix / kW, c = pix % kW;
    ASSERT_NE(c, kW - 1) << "outside the mask";
    ASSERT_FALSE(r == 0 && c == 0) << "zero normal";
    EXPECT_TRUE(torch::allclose(cap.normals[p], normals[pix], 0, 1e-12)) << "pixel " << r << ", " << c;
    for (int64_t j = 0; j < kM; ++j)
      EXPECT_TRUE(torch::allclose(cap.obs.I[p][j], tiny_image(j)[r][c], 0, 1e-12)) << r << ", " << c << ", " << j;
  }
  EXPECT_TRUE(torch::allclose(cap.light_dirs, tiny_dirs(), 0, 1e-9));
  EXPECT_TRUE(torch::allclose(cap.obs.L[3], tiny_intensities(), 0, 1e-12));
  // i.n, o.n = n_z; M: i.n > 1e-3 and not saturated.
  auto cos_i = (cap.normals.unsqueeze(1) * cap.light_dirs.unsqueeze(0)).sum(2);
  EXPECT_TRUE(torch::allclose(cap.obs.P.select(2, 0), cos_i, 0, 1e-12));
  EXPECT_TRUE(torch::allclose(cap.obs.P.select(2, 1), cap.normals.select(1, 2).unsqueeze(1).expand({n_p, kM}), 0,
                              1e-12));
  EXPECT_TRUE(torch::equal(cap.obs.M, (cos_i > 1e-3) & ~cap.saturated));
  EXPECT_GT((cos_i <= 1e-3).sum().item<int64_t>(), 0) << "the test should cover below-horizon lights";
  ASSERT_EQ(cap.saturated.sum().item<int64_t>(), 1);
  const int64_t p11 = (cap.pixel_index == 1 * kW + 1).nonzero()[0][0].item<int64_t>();
  EXPECT_TRUE(cap.saturated[p11][2].item<bool>());
  // Saturation above 1 disables the test.
  auto no_sat = den::load_diligent(dir.path.string(), den::DiligentOptions().saturation(1.5));
  EXPECT_EQ(no_sat.saturated.sum().item<int64_t>(), 0);
  EXPECT_EQ(no_sat.obs.I.scalar_type(), torch::kFloat32);
}

TEST(DiligentSynthetic, SixteenBitAndDrops) {
  TempDir dir;
  write_tiny_folder(dir, 16);
  auto cap = den::load_diligent(dir.path.string(),
                                den::DiligentOptions().drop_first(1).drop_images({3, 1}).dtype(torch::kFloat64));
  EXPECT_EQ(cap.bit_depth, 16);
  ASSERT_EQ(cap.obs.m(), 1);
  EXPECT_EQ(cap.diligent.image_indices, (std::vector<int64_t>{2}));
  EXPECT_EQ(cap.image_names, (std::vector<std::string>{image_name(2)}));
  EXPECT_TRUE(torch::allclose(cap.diligent.light_intensities[0], tiny_intensities()[2], 0, 1e-12));
  const int64_t pix = cap.pixel_index[5].item<int64_t>();
  EXPECT_LE((cap.obs.I[5][0] - tiny_image(2)[pix / kW][pix % kW]).abs().max().item<double>(), 0.5 / 65535 + 1e-12);
}

// ---------------------------------------------------------------------------------------------------------
// Malformed folders: each throws c10::Error naming the offending file.

void expect_load_error(const TempDir& dir, const std::vector<std::string>& parts,
                       const den::DiligentOptions& options = {}) {
  try {
    den::load_diligent(dir.path.string(), options);
    ADD_FAILURE() << "expected a c10::Error";
  } catch (const c10::Error& e) {
    const std::string msg = e.what_without_backtrace();
    for (const auto& p : parts) EXPECT_NE(msg.find(p), std::string::npos) << "message lacks '" << p << "': " << msg;
  }
}

TEST(DiligentErrors, MissingFiles) {
  for (const char* name : {"filenames.txt", "light_directions.txt", "light_intensities.txt", "mask.png",
                           "Normal_gt.mat", "img_2.png"}) {
    TempDir dir;
    write_tiny_folder(dir);
    fs::remove(dir.file(name));
    SCOPED_TRACE(name);
    expect_load_error(dir, {dir.file(name)});
  }
  expect_load_error(TempDir(), {"filenames.txt"});
  EXPECT_THROW(den::load_diligent("/nonexistent/ballPNG"), c10::Error);
}

TEST(DiligentErrors, RowCountsDisagree) {
  TempDir dir;
  write_tiny_folder(dir);
  write_text(dir.file("light_directions.txt"), table(tiny_dirs().slice(0, 0, kM - 1)));
  expect_load_error(dir, {dir.file("light_directions.txt"), "3 rows", "filenames.txt", "lists 4 images"});
  write_tiny_folder(dir);
  write_text(dir.file("light_intensities.txt"), table(torch::cat({tiny_intensities(), tiny_intensities()})));
  expect_load_error(dir, {dir.file("light_intensities.txt"), "8 rows"});
  write_tiny_folder(dir);
  write_text(dir.file("filenames.txt"), "");
  expect_load_error(dir, {dir.file("filenames.txt"), "empty"});
}

TEST(DiligentErrors, BadNumbers) {
  TempDir dir;
  write_tiny_folder(dir);
  write_text(dir.file("light_directions.txt"), "0 0 1\n0.5 0 0.866\n0 -0.6 zero\n0 0 1\n");
  expect_load_error(dir, {dir.file("light_directions.txt"), "line 3", "'zero'"});
  write_text(dir.file("light_directions.txt"), "0 0 1\n0.5 0 0.866\n0 -0.6 0.8\n0 0 2\n");
  expect_load_error(dir, {dir.file("light_directions.txt"), "row 4", "unit vectors"});
  write_tiny_folder(dir);
  write_text(dir.file("light_intensities.txt"), "1 1 1\n1 1 1\n1 0 1\n1 1 1\n");
  expect_load_error(dir, {dir.file("light_intensities.txt"), "row 3", "> 0"});
  write_text(dir.file("light_intensities.txt"), "1 1 1\n1 1\n1 1 1\n1 1 1\n");
  expect_load_error(dir, {dir.file("light_intensities.txt"), "line 2", "found 2 values"});
}

TEST(DiligentErrors, NormalFileMalformed) {
  TempDir dir;
  write_tiny_folder(dir);
  den::write_mat_arrays(dir.file("Normal_gt.mat"), {{"normals", tiny_normals()}});
  expect_load_error(dir, {dir.file("Normal_gt.mat"), "'Normal_gt'", "normals"});
  den::write_mat_arrays(dir.file("Normal_gt.mat"), {{"Normal_gt", tiny_normals().transpose(0, 1)}});
  expect_load_error(dir, {dir.file("Normal_gt.mat"), "Normal_gt has size", "H x W x 3", "mask.png"});
  den::write_mat_arrays(dir.file("Normal_gt.mat"), {{"Normal_gt", tiny_normals().select(2, 0)}});
  expect_load_error(dir, {dir.file("Normal_gt.mat"), "H x W x 3"});
  write_text(dir.file("Normal_gt.mat"), "MATLAB 5.0 MAT-file, but not really");
  expect_load_error(dir, {dir.file("Normal_gt.mat")});
  den::write_mat_arrays(dir.file("Normal_gt.mat"), {{"Normal_gt", torch::zeros({kH, kW, 3})}});
  expect_load_error(dir, {"no valid point", dir.file("Normal_gt.mat")});
}

TEST(DiligentErrors, ImageMalformed) {
  TempDir dir;
  write_tiny_folder(dir);
  den::write_png(dir.file("img_1.png"), torch::zeros({kH, kW + 1, 3}));
  expect_load_error(dir, {dir.file("img_1.png"), "6 x 6 (W x H)", "expected 5 x 6"});
  den::write_png(dir.file("img_1.png"), torch::zeros({kH, kW, 1}));
  expect_load_error(dir, {dir.file("img_1.png"), "1 channels", "RGB"});
  den::write_png(dir.file("img_1.png"), tiny_image(1), den::PngWriteOptions().bit_depth(16));
  expect_load_error(dir, {dir.file("img_1.png"), "16-bit", "one bit depth"});
  write_text(dir.file("img_1.png"), "garbage");
  expect_load_error(dir, {dir.file("img_1.png"), "not a PNG"});
  write_tiny_folder(dir);
  den::write_png(dir.file("mask.png"), torch::ones({kH + 1, kW, 1}));
  expect_load_error(dir, {dir.file("Normal_gt.mat"), "[7, 5, 3]"});
}

TEST(DiligentErrors, ImageNamesOutsideTheFolderAreRefused) {
  // From the fuzzer: "/work/" in filenames.txt must not be read as that directory, and the error must name the
  // folder and the list. Each name here would read a file outside the folder.
  for (const std::string bad : {"/work/", "/etc/passwd", "../img_1.png", "sub/../../img_1.png"}) {
    SCOPED_TRACE(bad);
    TempDir dir;
    write_tiny_folder(dir);
    write_text(dir.file("filenames.txt"), "img_0.png\nimg_1.png\n" + bad + "\nimg_3.png\n");
    expect_load_error(dir, {dir.file("filenames.txt"), "line 3", "'" + bad + "'", "relative path"});
  }
  // A relative name inside the folder still loads (and a missing one names its path in the folder).
  TempDir dir;
  write_tiny_folder(dir);
  write_text(dir.file("filenames.txt"), "img_0.png\n./img_1.png\nimg_2.png\nimg_3.png\n");
  EXPECT_EQ(den::load_diligent(dir.path.string()).image_names.at(1), "./img_1.png");
  write_text(dir.file("filenames.txt"), "img_0.png\nsub/img_1.png\nimg_2.png\nimg_3.png\n");
  expect_load_error(dir, {dir.file("sub/img_1.png")});
}

TEST(DiligentErrors, BadOptions) {
  TempDir dir;
  write_tiny_folder(dir);
  expect_load_error(dir, {"drop_images", "[0, 4)"}, den::DiligentOptions().drop_images({4}));
  expect_load_error(dir, {"drops all 4 images"}, den::DiligentOptions().drop_first(4));
  expect_load_error(dir, {"saturation"}, den::DiligentOptions().saturation(0));
  expect_load_error(dir, {"min_cosine"}, den::DiligentOptions().min_cosine(1.5));
  expect_load_error(dir, {"dtype"}, den::DiligentOptions().dtype(torch::kInt32));
  expect_load_error(dir, {"colocated"}, den::DiligentOptions().brdf(den::BrdfOptions().colocated(true)));
}

// ---------------------------------------------------------------------------------------------------------
// The real data in ../shared (skipped without it).

std::string shared_dir() {
#ifdef DEN_SHARED_DIR
  return DEN_SHARED_DIR;
#else
  return "../shared";
#endif
}
std::string diligent_dir(const std::string& rel) { return shared_dir() + "/data/diligent/" + rel; }

#define REQUIRE_FOLDER(path)                                                                        \
  if (!fs::is_directory(path)) GTEST_SKIP() << "DiLiGenT data not found at " << (path)              \
                                            << " (../shared is absent): skipping the real-data test"

// Pearson correlation of two 1-D float64 tensors.
double correlation(torch::Tensor a, torch::Tensor b) {
  a = a - a.mean();
  b = b - b.mean();
  return ((a * b).sum() / (a.norm() * b.norm())).item<double>();
}

// The point whose pixel is (r, c), or -1.
int64_t point_at(const den::Capture& cap, int64_t r, int64_t c) {
  auto hit = (cap.pixel_index == r * cap.width + c).nonzero();
  return hit.size(0) ? hit[0][0].item<int64_t>() : -1;
}

// Normal orientation on a ball: centre faces the camera, the left edge points left, the top edge up; and
// Lambertian shading max(0, n.l) correlates with the images.
void check_ball_geometry(const den::Capture& cap, const char* label) {
  auto rows = cap.pixel_index.div(cap.width, "floor").to(torch::kFloat64);
  auto cols = cap.pixel_index.remainder(cap.width).to(torch::kFloat64);
  const int64_t rc = std::lround(rows.mean().item<double>()), cc = std::lround(cols.mean().item<double>());
  const int64_t centre = point_at(cap, rc, cc);
  ASSERT_GE(centre, 0);
  auto nc = cap.normals[centre].to(torch::kFloat64);
  auto on_row = cap.pixel_index.div(cap.width, "floor") == rc;
  auto on_col = cap.pixel_index.remainder(cap.width) == cc;
  const int64_t left = cols.masked_select(on_row).min().item<int64_t>();
  const int64_t top = rows.masked_select(on_col).min().item<int64_t>();
  const int64_t radius = cc - left;
  // 5% of the radius inside the rim: sin(acos(0.95)) ~ 0.3, so the normal is within ~18 degrees of the rim's.
  const int64_t in = std::max<int64_t>(1, radius / 20);
  auto nl = cap.normals[point_at(cap, rc, left + in)].to(torch::kFloat64);
  auto nt = cap.normals[point_at(cap, top + in, cc)].to(torch::kFloat64);
  std::cout << "[ " << label << " ] centre (" << rc << ", " << cc << ") n = " << nc.unsqueeze(0)
            << "; left (" << rc << ", " << left + in << ") n = " << nl.unsqueeze(0) << "; top (" << top + in
            << ", " << cc << ") n = " << nt.unsqueeze(0) << std::endl;
  EXPECT_GT(nc[2].item<double>(), 0.99) << label << ": the centre of the ball faces the camera";
  EXPECT_LT(nl[0].item<double>(), -0.8) << label << ": the left rim points left (x < 0)";
  EXPECT_GT(nt[1].item<double>(), 0.8) << label << ": the top rim points up (y > 0)";
  // Shading: grey pixel / intensity against max(0, n.l), per image. The ball is shiny: within ~20 degrees of
  // the mirror direction (h.n > cos 20) the highlight dominates, so the Lambertian check leaves those points
  // out; the figure over all points is printed too.
  auto I = cap.obs.I.to(torch::kFloat64);
  auto grey = (I / cap.obs.L.to(torch::kFloat64)).mean(2);
  auto shading = [&](const torch::Tensor& n) {
    return (n.unsqueeze(1) * cap.light_dirs.to(torch::kFloat64).unsqueeze(0)).sum(2).clamp_min(0.0);
  };
  auto normals = cap.normals.to(torch::kFloat64);
  auto shade = shading(normals);
  auto diffuse = cap.obs.P.select(2, 2).to(torch::kFloat64) < std::cos(20.0 * M_PI / 180.0);
  // The same check with the normals read wrongly: x mirrored, y mirrored, x and y swapped (a transposed read).
  auto mirror_x = normals.clone(), mirror_y = normals.clone();
  mirror_x.select(1, 0).neg_();
  mirror_y.select(1, 1).neg_();
  auto swapped = torch::stack({normals.select(1, 1), normals.select(1, 0), normals.select(1, 2)}, 1);
  const std::vector<torch::Tensor> wrong{shading(mirror_x), shading(mirror_y), shading(swapped)};
  double worst = 1.0, mean = 0.0, worst_all = 1.0, mean_all = 0.0;
  std::vector<double> wrong_mean(wrong.size(), 0.0);
  const int64_t m = cap.obs.m();
  for (int64_t j = 0; j < m; ++j) {
    auto keep = diffuse.select(1, j);
    auto g = grey.select(1, j);
    const double r = correlation(g.masked_select(keep), shade.select(1, j).masked_select(keep));
    const double r_all = correlation(g, shade.select(1, j));
    worst = std::min(worst, r);
    mean += r / m;
    worst_all = std::min(worst_all, r_all);
    mean_all += r_all / m;
    for (size_t w = 0; w < wrong.size(); ++w)
      wrong_mean[w] += correlation(g.masked_select(keep), wrong[w].select(1, j).masked_select(keep)) / m;
  }
  std::cout << "[ " << label << " ] Lambertian correlation over " << m << " images, away from the highlight: min "
            << std::setprecision(4) << worst << ", mean " << mean << "; all points: min " << worst_all << ", mean "
            << mean_all << "; mean with x mirrored " << wrong_mean[0] << ", y mirrored " << wrong_mean[1]
            << ", x/y swapped " << wrong_mean[2] << std::endl;
  EXPECT_GT(worst, 0.9) << label << ": the images must follow max(0, n.l) on the ball";
  EXPECT_GT(worst_all, 0.7) << label << ": even with the highlight the shading must dominate";
  for (size_t w = 0; w < wrong.size(); ++w) EXPECT_LT(wrong_mean[w], 0.7) << label << ": wrong orientation " << w;
}

// Load time, n_p, intensity range, saturated fraction, for the report.
void describe(const den::Capture& cap, const std::string& folder, double seconds) {
  auto I = cap.obs.I;
  const auto mask = den::read_png(folder + "/mask.png").pixels;
  std::cout << "[ " << cap.name << " ] " << cap.width << " x " << cap.height << ", " << cap.bit_depth
            << "-bit, m = " << cap.obs.m() << ", mask " << (mask > 0).any(2).sum().item<int64_t>()
            << " pixels, n_p = " << cap.obs.n_p() << ", loaded in " << std::setprecision(3)
            << seconds << " s; I in [" << I.min().item<double>() << ", " << I.max().item<double>()
            << "], mean " << I.mean().item<double>() << "; intensities in [" << cap.diligent.light_intensities.min().item<double>()
            << ", " << cap.diligent.light_intensities.max().item<double>() << "]; saturated "
            << 100.0 * cap.saturated.to(torch::kFloat64).mean().item<double>() << "%; valid "
            << 100.0 * cap.obs.M.to(torch::kFloat64).mean().item<double>() << "%" << std::endl;
}

den::Capture timed_load(const std::string& folder, double* seconds,
                                const den::DiligentOptions& options = {}) {
  const auto t0 = std::chrono::steady_clock::now();
  auto cap = den::load_diligent(folder, options);
  *seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return cap;
}

TEST(DiligentReal, BallCrop8Bit) {
  const auto folder = diligent_dir("pmsData_crop/ballPNG");
  REQUIRE_FOLDER(folder);
  double s = 0;
  auto cap = timed_load(folder, &s);
  describe(cap, folder, s);
  EXPECT_EQ(cap.name, "ball");
  EXPECT_EQ(cap.bit_depth, 8);
  EXPECT_EQ(cap.height, 172);
  EXPECT_EQ(cap.width, 172);
  EXPECT_EQ(cap.obs.m(), 96);
  EXPECT_EQ(cap.obs.I.scalar_type(), torch::kFloat32);
  EXPECT_GE(cap.obs.I.min().item<double>(), 0.0);
  EXPECT_LE(cap.obs.I.max().item<double>(), 1.0);
  auto k = cap.obs.I.to(torch::kFloat64) * 255.0;
  EXPECT_LE((k - k.round()).abs().max().item<double>(), 1e-4) << "8-bit values are k / 255";
  EXPECT_TRUE(torch::allclose(cap.normals.norm(2, 1), torch::ones({cap.obs.n_p()}), 0, 1e-5));
  check_ball_geometry(cap, "ball crop");
}

TEST(DiligentReal, Ball16Bit) {
  const auto folder = diligent_dir("pmsData/ballPNG");
  REQUIRE_FOLDER(folder);
  double s = 0;
  auto cap = timed_load(folder, &s);
  describe(cap, folder, s);
  EXPECT_EQ(cap.bit_depth, 16);
  EXPECT_EQ(cap.height, 512);
  EXPECT_EQ(cap.width, 612);
  EXPECT_EQ(cap.obs.m(), 96);
  EXPECT_GE(cap.obs.I.min().item<double>(), 0.0);
  EXPECT_LE(cap.obs.I.max().item<double>(), 1.0);
  check_ball_geometry(cap, "ball 16-bit");
}

// The crop is a window of the full image; find it through the normal maps (equal normals at equal pixels),
// then compare pixel values: the crop's 8-bit value is about the 16-bit value / 257, i.e. both read as about
// the same fraction of full scale.
TEST(DiligentReal, Ball8BitCropMatches16Bit) {
  const auto full_dir = diligent_dir("pmsData/ballPNG"), crop_dir = diligent_dir("pmsData_crop/ballPNG");
  REQUIRE_FOLDER(full_dir);
  REQUIRE_FOLDER(crop_dir);
  const auto opt = den::DiligentOptions().dtype(torch::kFloat64).saturation(2.0);
  auto full = den::load_diligent(full_dir, opt);
  auto crop = den::load_diligent(crop_dir, opt);
  ASSERT_EQ(full.obs.m(), crop.obs.m());
  for (int64_t j = 0; j < full.obs.m(); ++j) ASSERT_EQ(full.image_names[j], crop.image_names[j]);
  EXPECT_TRUE(torch::allclose(full.light_dirs, crop.light_dirs, 0, 1e-4));
  EXPECT_TRUE(torch::allclose(full.diligent.light_intensities, crop.diligent.light_intensities, 0, 1e-4));

  // Per-image mean over each capture's own object pixels: the same object, so nearly equal.
  auto mean_full = full.obs.I.mean(torch::IntArrayRef{0, 2});
  auto mean_crop = crop.obs.I.mean(torch::IntArrayRef{0, 2});
  auto ratio = mean_crop / mean_full;
  std::cout << "[ ball ] per-image mean ratio crop 8-bit / full 16-bit: [" << ratio.min().item<double>() << ", "
            << ratio.max().item<double>() << "], mean " << ratio.mean().item<double>() << std::endl;
  EXPECT_NEAR(ratio.mean().item<double>(), 1.0, 0.05);

  // Alignment: the full normal map's point whose normal equals the crop's centre point's normal.
  const int64_t pc = crop.obs.n_p() / 2;
  auto d = (full.normals - crop.normals[pc]).abs().amax(1);
  const int64_t best = d.argmin().item<int64_t>();
  const double gap = d[best].item<double>();
  std::cout << "[ ball ] crop centre normal found in the full map at distance " << gap << std::endl;
  // The crop is documented as a window of the same data (docs/design.md 8): its normals must be found exactly. A gap
  // means the crop or the loader's orientation is wrong, which is what this test is for: fail, do not skip.
  ASSERT_LE(gap, 1e-6) << "the crop's centre normal is not in the full normal map: the crop is not an exact window "
                          "of the full map, or one of the two is loaded with another orientation";
  const int64_t pix_c = crop.pixel_index[pc].item<int64_t>(), pix_f = full.pixel_index[best].item<int64_t>();
  const int64_t dy = pix_f / full.width - pix_c / crop.width, dx = pix_f % full.width - pix_c % crop.width;
  std::cout << "[ ball ] crop offset in the full image: row " << dy << ", col " << dx << std::endl;
  // Map every crop point into the full image.
  auto cr = crop.pixel_index.div(crop.width, "floor") + dy, cc = crop.pixel_index.remainder(crop.width) + dx;
  auto lookup = torch::full({full.height * full.width}, -1, torch::kInt64);
  lookup.index_put_({full.pixel_index}, torch::arange(full.obs.n_p(), torch::kInt64));
  auto idx = lookup.index_select(0, cr * full.width + cc);
  auto both = idx >= 0;
  EXPECT_GT(both.to(torch::kFloat64).mean().item<double>(), 0.95) << "the crop's points lie on the full object";
  auto f_idx = idx.masked_select(both), c_idx = both.nonzero().squeeze(1);
  EXPECT_LT((full.normals.index_select(0, f_idx) - crop.normals.index_select(0, c_idx)).abs().max().item<double>(),
            1e-6);
  // The crop's 8-bit values are the 16-bit values truncated to their high byte (k8 = k16 >> 8, found on this
  // data), not rounded k16 / 257. With k16 = 256 a + b (0 <= a, b <= 255), k8 = a and
  // I16 - I8 = k16 / 65535 - 257 a / 65535 = (b - a) / 65535, i.e. (b - a) / 257 of an 8-bit step: within
  // (-1, 1) / 255, and on a dark object (small a) about +0.4 / 255 on average: the crop reads lower.
  auto k16 = (full.obs.I.index_select(0, f_idx) * 65535.0).round();
  auto k8 = (crop.obs.I.index_select(0, c_idx) * 255.0).round();
  const double high_byte = (torch::floor(k16 / 256.0) == k8).to(torch::kFloat64).mean().item<double>();
  const double rounded = (torch::round(k16 / 257.0) == k8).to(torch::kFloat64).mean().item<double>();
  auto diff = full.obs.I.index_select(0, f_idx) - crop.obs.I.index_select(0, c_idx);
  std::cout << "[ ball ] aligned observations: k8 == k16 >> 8 for " << 100 * high_byte << "%, k8 == round(k16 / 257) for "
            << 100 * rounded << "%; I16 - I8 in [" << diff.min().item<double>() * 255 << ", "
            << diff.max().item<double>() * 255 << "] / 255, mean " << diff.mean().item<double>() * 255 << " / 255"
            << std::endl;
  EXPECT_GT(high_byte, 0.99);
  EXPECT_GT(diff.min().item<double>(), -1.0 / 255);
  EXPECT_LT(diff.max().item<double>(), 1.0 / 255);
}

TEST(DiligentReal, AllCropsLoad) {
  for (const char* object : {"ball", "cat", "goblet", "pot1", "pot2"}) {
    const auto folder = diligent_dir(std::string("pmsData_crop/") + object + "PNG");
    REQUIRE_FOLDER(folder);
    double s = 0;
    auto cap = timed_load(folder, &s);
    describe(cap, folder, s);
    EXPECT_EQ(cap.name, object);
    EXPECT_EQ(cap.bit_depth, 8);
    EXPECT_EQ(cap.obs.m(), 96);
    EXPECT_GT(cap.obs.n_p(), 1000);
    EXPECT_GT(cap.obs.M.to(torch::kFloat64).mean().item<double>(), 0.5) << object;
    EXPECT_LT(cap.saturated.to(torch::kFloat64).mean().item<double>(), 0.05) << object;
    // Object points face the camera.
    EXPECT_GT((cap.normals.select(1, 2) > 0).to(torch::kFloat64).mean().item<double>(), 0.99) << object;
    EXPECT_NO_THROW(den::prepare(cap.obs, cap.brdf, cap.name));
  }
}

}  // namespace

