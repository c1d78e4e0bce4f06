#include <den/train/app/outputs.h>

#include <den/io/display.h>
#include <den/io/exr.h>
#include <den/io/files.h>
#include <den/io/png.h>
#include <den/modules/loss.h>
#include <den/train/tabulated_fit.h>

#include <ATen/Parallel.h>

#include <algorithm>
#include <atomic>
#include <functional>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

namespace den {
namespace fs = std::filesystem;
namespace {

/// Run the file writes `writes` on the intra-op threads, each thread taking the next one left (the first are the
/// largest), and clear them; the first failure is rethrown once every task has ended (the files written are
/// whole: each is renamed into place when complete).
void run_writes(std::vector<std::function<void()>>& writes) {
  std::atomic<size_t> next{0};
  const int64_t workers = std::min<int64_t>(at::get_num_threads(), static_cast<int64_t>(writes.size()));
  at::parallel_for(0, workers, 1, [&](int64_t, int64_t) {
    for (size_t k = next++; k < writes.size(); k = next++) writes[k]();
  });
  writes.clear();
}

void check_finite_output(const torch::Tensor& t, const std::string& what) {
  TORCH_CHECK(torch::isfinite(t).all().item<bool>(), "refusing to write ", what, ": it holds NaN or Inf");
}


void write_weight_map(const fs::path& dir, const FittedSvbrdf& fit, const Capture& c) {
  auto z = fit.weights();
  check_finite_output(z, "the blend weights");
  std::vector<std::string> names;
  for (int64_t k = 0; k < z.size(1); ++k) names.push_back("z" + std::to_string(k));
  auto mask = torch::ones({z.size(0), 1});
  names.push_back("mask");
  write_exr((dir / "weights.exr").string(), to_image(c, torch::cat({z, mask}, 1)), names);
  // The diffuse albedo of each point, sum_c z_c k_d,c (tabulated fits: B*'s last row), as a k_d texture.
  auto state = fit.state();
  if (!state.count("B")) return;
  const auto& B = state.at("B");
  auto kd = torch::matmul(z.to(torch::kFloat64), B.select(0, B.size(0) - 1).to(torch::kFloat64));  // [n_p, C]
  std::vector<std::string> kd_names = kd.size(1) == 3 ? std::vector<std::string>{"R", "G", "B"}
                                                      : std::vector<std::string>{"Y"};
  kd_names.push_back("A");
  write_exr((dir / "albedo.exr").string(), to_image(c, torch::cat({kd, mask.to(torch::kFloat64)}, 1)), kd_names);
}
}  // namespace

torch::Tensor to_image(const Capture& c, const torch::Tensor& values) {
  TORCH_CHECK(c.height > 0 && c.pixel_index.defined(), "to_image: ", c.source, " has no image space");
  auto img = torch::zeros({c.height * c.width, values.size(1)}, torch::kFloat32);
  img.index_copy_(0, c.pixel_index, values.to(torch::kFloat32));
  return img.view({c.height, c.width, values.size(1)});
}

void write_text(const fs::path& path, const std::string& text) { write_file_atomically(path.string(), text); }

void write_basis(const fs::path& dir, const FittedSvbrdf& fit) {
  auto state = fit.state();
  for (const auto& [name, t] : state) check_finite_output(t, "the fit's " + name);
  write_text(dir / "basis.json", fit.parameters().dump(1));
  if (state.count("B")) write_text(dir / "basis.csv", tabulated_basis_csv(state.at("B")));
}

void write_state(const fs::path& path, const FittedSvbrdf& fit) {
  torch::serialize::OutputArchive archive;
  for (const auto& [name, t] : fit.state()) archive.write(name, t);
  std::ostringstream bytes;
  archive.save_to(bytes);
  write_file_atomically(path.string(), bytes.str());
}

std::map<std::string, torch::Tensor> read_state(const fs::path& path) {
  TORCH_CHECK(fs::exists(path), "den eval: ", path.string(), " is missing: the fit's parameters are not there");
  torch::serialize::InputArchive archive;
  archive.load_from(path.string());
  std::map<std::string, torch::Tensor> state;
  for (const auto& key : archive.keys()) {
    torch::Tensor t;
    archive.read(key, t);
    state[key] = t;
  }
  return state;
}

void write_images(const fs::path& dir, const FittedSvbrdf& fit, const Capture& c, const CaptureSplit& s,
                  bool all) {
  if (c.height == 0) return;
  // The shown images: the first held-out one, the first and the middle training ones (every image with `all`;
  // the contact sheet and the exposure come from the shown three either way).
  std::vector<int64_t> shown;
  if (!s.test.empty()) shown.push_back(s.test.front());
  shown.push_back(s.train.front());
  shown.push_back(s.train[s.train.size() / 2]);
  std::vector<int64_t> pick = shown;
  if (all) {
    pick.clear();
    for (int64_t j = 0; j < c.obs.m(); ++j) pick.push_back(j);
  }
  fs::create_directories(dir / "images");
  const std::vector<std::string> rgb = c.obs.channels() == 3 ? std::vector<std::string>{"R", "G", "B"}
                                                              : std::vector<std::string>{"Y"};
  struct Views {
    torch::Tensor photo, render, error;  // [H, W, C] linear
  };
  auto views_of = [&](int64_t j) {
    auto prep = s.image(j);
    auto rendered = fit.render(prep).select(1, 0);  // [n_p, C]
    check_finite_output(rendered, "a rendered image");
    auto photo = prep.target.select(1, 0);
    return Views{to_image(c, photo), to_image(c, rendered), to_image(c, (rendered - photo).abs())};
  };
  // The shown views, rendered once: their photos set the exposure, and they are written with the rest.
  std::map<int64_t, Views> shown_views;
  std::vector<torch::Tensor> shown_photos;
  for (int64_t j : shown) {
    shown_views.emplace(j, views_of(j));
    shown_photos.push_back(shown_views.at(j).photo);
  }
  const double exposure = display_exposure(shown_photos);
  std::vector<std::vector<torch::Tensor>> sheet;
  nlohmann::json names = nlohmann::json::array();
  // The files are independent (each written to a temporary and renamed into place): they are encoded and
  // written on the intra-op threads, a file per task, rather than one after the other.
  std::vector<std::function<void()>> writes{[&] { write_weight_map(dir, fit, c); }};
  for (int64_t j : pick) {
    const auto cached = shown_views.find(j);
    const Views v = cached != shown_views.end() ? cached->second : views_of(j);
    const std::string base = (s.held_out(j) ? "test_" : "train_") + c.image_names[static_cast<size_t>(j)];
    const std::string stem = (dir / "images" / base.substr(0, base.find_last_of('.'))).string();
    const std::vector<std::pair<std::string, torch::Tensor>> files = {
        {"_photo", to_display(v.photo, exposure)},
        {"_render", to_display(v.render, exposure)},
        {"_error", to_display(v.error, exposure * kErrorDisplayGain)}};
    writes.emplace_back([=] { write_exr(stem + "_photo.exr", v.photo, rgb); });
    writes.emplace_back([=] { write_exr(stem + "_render.exr", v.render, rgb); });
    writes.emplace_back([=] { write_exr(stem + "_error.exr", v.error, rgb); });
    for (const auto& [suffix, shown_image] : files)
      writes.emplace_back([=, path = stem + suffix + ".png", image = shown_image] { write_png(path, image); });
    if (cached != shown_views.end()) {
      sheet.push_back({files[0].second, files[1].second, files[2].second});
      names.push_back(base);
    }
    if (writes.size() >= 24) run_writes(writes);  // (with `all`: a few views' images held at a time)
  }
  writes.insert(writes.begin(), [&] { write_png((dir / "contact_sheet.png").string(), contact_sheet(sheet)); });
  run_writes(writes);
  const nlohmann::json display = {
      {"png", "display-referred: srgb(clamp(exposure * linear, 0, 1)), IEC 61966-2-1; the EXRs are linear"},
      {"exposure", exposure},
      {"exposure_rule", "1 / the 99.5th percentile of the shown photos' brightest channel (pixels above 0)"},
      {"error_gain", kErrorDisplayGain},
      {"error_png", "srgb(clamp(error_gain * exposure * |render - photo|, 0, 1))"},
      {"contact_sheet", {{"file", "contact_sheet.png"}, {"columns", {"photo", "render", "error"}}, {"rows", names}}}};
  write_text(dir / "images" / "display.json", display.dump(1));
}

void write_trace(const fs::path& path, const FittedSvbrdf& fit) {
  std::ostringstream trace;
  trace << "seconds,mse,rmse,psnr_db\n";
  trace.precision(9);
  for (const auto& t : fit.trace)
    trace << t.seconds << "," << t.mse << "," << std::sqrt(t.mse) << "," << psnr_from_mse(t.mse) << "\n";
  write_text(path, trace.str());
}

}  // namespace den
