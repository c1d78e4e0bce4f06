// `den bench shadows`: what cast shadows from geometry are worth on a normal-map capture. The same fit runs
// with and without visibility (den/scene/normal_map_shadows.h), side by side; the JSON gives both fits'
// training and held-out PSNR, and the PSNR over the observations the height field puts in shadow; shadows.png
// shows the held-out image with the most shadowed pixels: photo, render without visibility, its error, render
// with visibility, its error (errors at images/display.json's gain).
#include "commands.h"

#include <den/io/display.h>
#include <den/io/png.h>
#include <den/modules/loss.h>
#include <den/train/app/outputs.h>
#include <den/train/app/run.h>

#include <filesystem>
#include <iostream>

namespace den::cli {
namespace {
namespace fs = std::filesystem;

const RunOptions kRunDefaults;

struct ShadowArgs {
  std::string data, out = "shadows", method = method_name(kRunDefaults.method());
  double seconds = kRunDefaults.trainer().seconds();
  int64_t epochs = kRunDefaults.trainer().epochs();
};

/// PSNR over the valid observations where `where` [n_p, m'] holds (0 when there are none).
double psnr_where(const PreparedObservations& obs, const torch::Tensor& rendered, const torch::Tensor& where) {
  const auto e = squared_error(rendered, obs, where);
  return e.n_values > 0 ? psnr_from_mse(e.mse().item<double>()) : 0.0;
}

void run_shadows(const ShadowArgs& a, const GlobalOptions& global) {
  apply_threads(global);
  TORCH_CHECK(!a.data.empty(), "bench shadows: --data must name a DiLiGenT folder");
  nlohmann::json fits;
  std::map<bool, SavedModel> saved;
  for (bool visibility : {false, true}) {
    const auto dir = (fs::path(a.out) / (visibility ? "visibility" : "no_visibility")).string();
    auto o = RunOptions(kRunDefaults).data(a.data).out(dir).method(parse_method(a.method)).visibility(visibility).progress(false);
    o.trainer(TrainerOptions(kRunDefaults.trainer()).seconds(a.seconds).epochs(a.epochs));
    auto j = run_fit(o);
    j.erase("trace");
    j.erase("per_image");
    fits[visibility ? "visibility" : "no_visibility"] = j;
    saved.emplace(visibility, load_saved_model(dir));
    std::cerr << "bench shadows: visibility " << (visibility ? "on" : "off") << ": " << j["psnr_db"] << " / "
              << j["psnr_test_db"] << " dB\n";
  }
  // The shadowed observations, by the visibility fit's V (the same photographs for both).
  const auto& with = saved.at(true).capture;
  const auto& without = saved.at(false).capture;
  TORCH_CHECK(with.capture.obs.V.defined(), "bench shadows: ", a.data, " gave no visibility");
  const auto V = with.capture.obs.V;
  auto shadow_psnr = [&](const SavedModel& s, const std::vector<int64_t>& images, const PreparedObservations& prep) {
    return psnr_where(prep, s.fit->render(prep), V.index_select(1, torch::tensor(images)) < 0.5);
  };
  nlohmann::json shadowed;
  for (const auto& [key, s] : std::map<std::string, const SavedModel*>{{"no_visibility", &saved.at(false)},
                                                                        {"visibility", &saved.at(true)}})
    shadowed[key] = {{"psnr_db", shadow_psnr(*s, s->capture.split.train, s->capture.split.prep_train)},
                     {"psnr_test_db", shadow_psnr(*s, s->capture.split.test, s->capture.split.prep_test)}};
  // The held-out image with the most shadowed valid pixels.
  int64_t best = -1, most = -1;
  for (int64_t j : with.split.test) {
    const int64_t count = ((V.select(1, j) < 0.5) & with.capture.obs.M.select(1, j)).sum().item<int64_t>();
    if (count > most) most = count, best = j;
  }
  TORCH_CHECK(best >= 0, "bench shadows: ", a.data, " has no held-out image");
  const auto photo = to_image(with.capture, with.split.image(best).target.select(1, 0));
  const auto render_off = to_image(without.capture, saved.at(false).fit->render(without.split.image(best)).select(1, 0));
  const auto render_on = to_image(with.capture, saved.at(true).fit->render(with.split.image(best)).select(1, 0));
  const double exposure = display_exposure({photo});
  auto shown = [&](const torch::Tensor& t, double gain) { return to_display(t, exposure * gain); };
  const auto sheet = contact_sheet({{shown(photo, 1), shown(render_off, 1), shown((render_off - photo).abs(), kErrorDisplayGain),
                                     shown(render_on, 1), shown((render_on - photo).abs(), kErrorDisplayGain)}});
  const auto png = (fs::path(a.out) / "shadows.png").string();
  write_png(png, sheet);
  const nlohmann::json report = {
      {"data", a.data},
      {"fits", fits},
      {"shadowed_observations", shadowed},
      {"figure", {{"file", png}, {"image", with.capture.image_names.at(best)}, {"shadowed_pixels", most},
                  {"columns", {"photo", "render without visibility", "error", "render with visibility", "error"}},
                  {"exposure", exposure}, {"error_gain", kErrorDisplayGain}}}};
  write_text(fs::path(a.out) / "shadows.json", report.dump(1));
  std::cout << report.dump() << std::endl;
}
}  // namespace

void add_shadows_bench(CLI::App& bench, const GlobalOptions& global) {
  auto a = std::make_shared<ShadowArgs>();
  auto* cmd = bench.add_subcommand("shadows",
                                   "A fit with and without cast shadows from the normals' height field, side by side");
  cmd->add_option("--data", a->data, "DiLiGenT folder")->required();
  cmd->add_option("--out", a->out, "folder for both fits, shadows.json and shadows.png");
  cmd->add_option("--method", a->method, "den, rden, io, dsc or acls")->check(CLI::IsMember(fit_methods()));
  cmd->add_option("--seconds", a->seconds, "time budget of each fit")->check(CLI::NonNegativeNumber);
  cmd->add_option("--epochs", a->epochs, "epoch cap of each fit")->check(CLI::NonNegativeNumber);
  add_json_flag(*cmd);
  cmd->callback([a, &global] { run_shadows(*a, global); });
}

}  // namespace den::cli
