#include <train/run.h>

#include <den/io/exr.h>
#include <den/io/png.h>
#include <train/baseline_acls.h>
#include <train/baseline_dsc.h>
#include <train/baseline_io.h>
#include <train/checkpoint.h>
#include <train/ground_truth.h>
#include <train/progress.h>
#include <train/tabulated_fit.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace den {
namespace fs = std::filesystem;
namespace {

struct Split {
  std::vector<int64_t> train, test;
  Observations obs_train, obs_test;
  PreparedObservations prep_train, prep_test;
};

Split split_capture(const Capture& c, int64_t stride) {
  Split s;
  s.test = held_out_images(c.obs.m(), stride);
  s.train = other_images(c.obs.m(), s.test);
  TORCH_CHECK(!s.train.empty(), "no training images left after holding out every ", stride, "th image");
  s.obs_train = select_images(c.obs, s.train);
  s.prep_train = prepare(s.obs_train, c.brdf, c.source);
  if (!s.test.empty()) {
    s.obs_test = select_images(c.obs, s.test);
    s.prep_test = prepare(s.obs_test, c.brdf, c.source);
  }
  return s;
}

/// z [n_p, n_c] of every point, from its training observations.
torch::Tensor encode_all(Den& model, const PreparedObservations& train) {
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> parts;
  for (int64_t s = 0; s < train.n_p(); s += 4096) {
    auto idx = torch::arange(s, std::min(train.n_p(), s + 4096), torch::kInt64);
    parts.push_back(model->encode(train.select(idx)));
  }
  return torch::cat(parts);
}

double mse_of(const torch::Tensor& rendered, const PreparedObservations& obs) {
  return (rendered - obs.target).pow(2).sum().item<double>() / static_cast<double>(std::max<int64_t>(1, obs.n_values()));
}

/// Where the training error sits: observations that are far darker than the model renders them (I < I^ / 4,
/// with I^ above 0.02) behave like cast shadows, which the model does not represent.
nlohmann::json error_breakdown(const torch::Tensor& rendered, const PreparedObservations& obs) {
  auto err2 = (rendered - obs.target).pow(2);
  auto lum_r = rendered.mean(-1), lum_i = obs.target.mean(-1);
  auto dark = obs.mask & (lum_r > 0.02) & (lum_i < 0.25 * lum_r);
  const double total = err2.sum().item<double>();
  const double dark_sse = (err2 * dark.unsqueeze(-1)).sum().item<double>();
  const double n_valid = obs.mask.sum().item<double>(), n_dark = dark.sum().item<double>();
  const double rest_mse = (total - dark_sse) / std::max(1.0, (n_valid - n_dark) * obs.channels());
  return {{"shadow_like_fraction", n_dark / std::max(1.0, n_valid)},
          {"shadow_like_sse_share", total > 0 ? dark_sse / total : 0.0},
          {"psnr_without_shadow_like_db", psnr_from_mse(rest_mse)}};
}

/// One entry per image of `images` (capture indices, in obs's image order): which images the model fits worst.
void add_per_image(nlohmann::json& out, const torch::Tensor& rendered, const PreparedObservations& obs,
                   const std::vector<int64_t>& images, const char* split) {
  auto sse = (rendered - obs.target).to(torch::kFloat64).pow(2).sum(torch::IntArrayRef{0, 2}).contiguous();  // [m]
  auto n = (obs.mask.sum(0) * obs.channels()).to(torch::kFloat64).contiguous();            // [m]
  for (size_t k = 0; k < images.size(); ++k) {
    const double count = n[k].item<double>(), mse = count > 0 ? sse[k].item<double>() / count : 0.0;
    out.push_back({{"image", images[k]}, {"split", split}, {"n_values", static_cast<int64_t>(count)},
                   {"rmse", std::sqrt(mse)}, {"psnr_db", count > 0 ? nlohmann::json(psnr_from_mse(mse)) : nlohmann::json()}});
  }
}

nlohmann::json metrics(const FittedSvbrdf& fit, const Split& s, const Capture& c) {
  auto rendered = fit.render(s.obs_train);
  const double mse = mse_of(rendered, s.prep_train);
  nlohmann::json j = {{"psnr_db", psnr_from_mse(mse)}, {"rmse", std::sqrt(mse)},
                      {"error_breakdown", error_breakdown(rendered, s.prep_train)}};
  nlohmann::json per_image = nlohmann::json::array();
  add_per_image(per_image, rendered, s.prep_train, s.train, "train");
  if (!s.test.empty()) {
    auto rendered_test = fit.render(s.obs_test);
    add_per_image(per_image, rendered_test, s.prep_test, s.test, "test");
    const double mse_test = mse_of(rendered_test, s.prep_test);
    j["psnr_test_db"] = psnr_from_mse(mse_test);
    j["rmse_test"] = std::sqrt(mse_test);
  } else {
    j["psnr_test_db"] = nullptr;
    j["rmse_test"] = nullptr;
  }
  std::sort(per_image.begin(), per_image.end(),
            [](const nlohmann::json& a, const nlohmann::json& b) { return a.at("image") < b.at("image"); });
  j["per_image"] = std::move(per_image);
  auto state = fit.state();
  if (c.z_true.defined() && c.z_true.size(1) == fit.n_c() && state.count("B")) {
    auto z = fit.weights();
    auto m = match_bases(z, c.z_true, state.at("B"), c.B_true);
    // theta_h <= 20 degrees: the part of the NDF that every point of the built-in capture observes.
    auto sv = compare_svbrdf(z, state.at("B"), c.z_true, c.B_true, 20.0 * M_PI / 180.0);
    j["ground_truth"] = {{"basis_z_mae", m.z_mae},          {"basis_kd_rel_err", m.kd_rel_err},
                         {"basis_ks_rel_err", m.ks_rel_err}, {"point_kd_rel_err", sv.kd_rel_err},
                         {"point_ndf_rel_err", sv.ndf_rel_err}};
  }
  return j;
}

void write_text(const fs::path& path, const std::string& text) {
  const auto tmp = path.string() + ".tmp";
  {
    std::ofstream f(tmp);
    TORCH_CHECK(f.good(), "cannot write ", tmp);
    f << text;
    TORCH_CHECK(f.good(), "writing ", tmp, " failed");
  }
  fs::rename(tmp, path);
}

void check_finite_output(const torch::Tensor& t, const std::string& what) {
  TORCH_CHECK(torch::isfinite(t).all().item<bool>(), "refusing to write ", what, ": it holds NaN or Inf");
}

/// [n_p, K] per-point values to an [H, W, K] image (zero outside the points).
torch::Tensor to_image(const Capture& c, const torch::Tensor& values) {
  auto img = torch::zeros({c.height * c.width, values.size(1)}, torch::kFloat32);
  img.index_copy_(0, c.pixel_index, values.to(torch::kFloat32));
  return img.view({c.height, c.width, values.size(1)});
}

void write_basis(const fs::path& dir, const FittedSvbrdf& fit) {
  auto state = fit.state();
  for (const auto& [name, t] : state) check_finite_output(t, "the fit's " + name);
  write_text(dir / "basis.json", fit.parameters().dump(1));
  if (state.count("B")) write_text(dir / "basis.csv", tabulated_basis_csv(state.at("B")));
}

/// Every tensor of the fit, for den eval (DEN's own model goes to checkpoint.pt).
void write_state(const fs::path& path, const FittedSvbrdf& fit) {
  torch::serialize::OutputArchive archive;
  for (const auto& [name, t] : fit.state()) archive.write(name, t);
  const auto tmp = path.string() + ".tmp";
  archive.save_to(tmp);
  fs::rename(tmp, path);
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

void write_images(const fs::path& dir, const FittedSvbrdf& fit, const Capture& c, const Split& s) {
  if (c.height == 0) return;
  auto z = fit.weights();
  check_finite_output(z, "the blend weights");
  std::vector<std::string> names;
  for (int64_t k = 0; k < z.size(1); ++k) names.push_back("z" + std::to_string(k));
  auto mask = torch::ones({z.size(0), 1});
  names.push_back("mask");
  write_exr((dir / "weights.exr").string(), to_image(c, torch::cat({z, mask}, 1)), names);
  // A few images: the first held-out one, the first and the middle training ones.
  std::vector<int64_t> pick;
  if (!s.test.empty()) pick.push_back(s.test.front());
  pick.push_back(s.train.front());
  pick.push_back(s.train[s.train.size() / 2]);
  fs::create_directories(dir / "images");
  const std::vector<std::string> rgb = c.obs.channels() == 3 ? std::vector<std::string>{"R", "G", "B"}
                                                              : std::vector<std::string>{"Y"};
  for (int64_t j : pick) {
    auto one = select_images(c.obs, {j});
    auto prep = prepare(one, c.brdf, c.source);
    auto rendered = fit.render(one).select(1, 0);   // [n_p, C]
    auto photo = prep.target.select(1, 0);
    check_finite_output(rendered, "a rendered image");
    auto err = (rendered - photo).abs();
    const bool held = std::find(s.test.begin(), s.test.end(), j) != s.test.end();
    const std::string base = (held ? "test_" : "train_") + c.image_names[static_cast<size_t>(j)];
    const std::string stem = (dir / "images" / base.substr(0, base.find_last_of('.'))).string();
    for (auto& [suffix, t] : std::vector<std::pair<std::string, torch::Tensor>>{{"_photo", photo}, {"_render", rendered}, {"_error", err}}) {
      auto img = to_image(c, t);
      write_exr(stem + suffix + ".exr", img, rgb);
      // PNG for a quick look: the error map stretched so its largest value is white.
      auto shown = suffix == "_error" ? img / std::max(1e-12, img.max().item<double>()) : img;
      write_png(stem + suffix + ".png", shown);
    }
  }
}

nlohmann::json model_json(const RunOptions& o, const Capture& c, const std::string& method, int64_t n_c) {
  const auto& b = o.brdf();
  return {{"data", o.data()},      {"method", method},        {"n_c", n_c},
          {"channels", c.obs.channels()},
          {"n_s", b.n_s()},        {"n_t", b.n_t()},          {"shadowing", b.shadowing()},
          {"fresnel", b.fresnel()}, {"colocated", c.brdf.colocated()}, {"f0", c.f0},
          {"test_stride", o.test_stride()}, {"drop_first", o.drop_first()}, {"seed", o.trainer().seed()},
          {"dtype", o.dtype() == torch::kFloat64 ? "float64" : "float32"}, {"exact_shadowing", o.exact_shadowing()},
          {"normal_noise_deg", o.normal_noise_deg()}, {"general_model", o.general_model()}};
}

Den make_model(int64_t n_c, int64_t channels, const BrdfOptions& brdf, double f0, uint64_t seed,
               bool exact_shadowing = false, torch::ScalarType dtype = torch::kFloat32) {
  torch::manual_seed(seed);  // the encoder's Glorot initialisation
  Den model(DenOptions(n_c, channels).brdf(brdf).f0(f0).exact_shadowing(exact_shadowing));
  model->to(dtype);
  return model;
}

/// DEN's result as a fit: z from the encoder on the training observations.
std::unique_ptr<FittedSvbrdf> den_fit(const std::string& method, Den& model, const Split& s) {
  return make_tabulated_fit(method, encode_all(model, s.prep_train), model->rp->B.detach(), model->options.f0(),
                            model->options.brdf());
}

bool is_den(const std::string& method) { return method == "den" || method == "rden"; }
}  // namespace

const std::vector<std::string>& fit_methods() {
  static const std::vector<std::string> m{"den", "rden", "io", "dsc", "acls"};
  return m;
}

nlohmann::json run_fit(const RunOptions& options) {
  auto o = options;
  TORCH_CHECK(std::find(fit_methods().begin(), fit_methods().end(), o.method()) != fit_methods().end(),
              "den fit: unknown method '", o.method(), "'; expected den, rden, io, dsc or acls");
  if (o.method() == "rden") o.init(InitMethod::Random);
  if (o.method() == "den" && o.init() == InitMethod::Random) o.method("rden");
  auto capture =
      load_capture(o.data(), CaptureOptions().drop_first(o.drop_first()).brdf(o.brdf()).seed(o.trainer().seed()));
  TORCH_CHECK(o.dtype() == torch::kFloat32 || o.dtype() == torch::kFloat64, "den fit: dtype must be float32 or float64");
  if (capture.obs.I.scalar_type() != o.dtype()) capture = with_dtype(capture, o.dtype());
  if (o.normal_noise_deg() > 0) capture = perturb_normals(capture, o.normal_noise_deg(), o.trainer().seed());
  if (o.general_model()) capture = expand_colocated(capture);
  // ACLS: Alldrin et al.'s 3 bases (DiLiGenT's own ACLS fits); the others: the capture's known count, else 9.
  if (o.n_c() <= 0) o.n_c(o.method() == "acls" ? 3 : capture.z_true.defined() ? capture.z_true.size(1) : 9);
  auto split = split_capture(capture, o.test_stride());
  fs::path out = o.out();
  if (!o.out().empty()) fs::create_directories(out);

  std::unique_ptr<FittedSvbrdf> result;
  nlohmann::json run;  // how the fit went
  if (is_den(o.method())) {
    auto model = make_model(o.n_c(), capture.obs.channels(), capture.brdf, capture.f0, o.trainer().seed(),
                            o.exact_shadowing(), o.dtype());
    auto init = initialise_basis(split.obs_train, split.prep_train, o.n_c(), capture.f0,
                                 InitOptions().method(o.init()).seed(o.trainer().seed()));
    model->set_basis(init.B);
    run["psnr_init_db"] = psnr_from_mse(evaluate_mse(model, split.prep_train));
    auto trainer = o.trainer();
    if (!o.out().empty()) {
      trainer.checkpoint((out / "checkpoint.pt").string()).resume(o.resume());
      auto fp = trainer.fingerprint();
      fp["init"] = o.init() == InitMethod::KMeans ? "kmeans" : "random";
      fp["test_stride"] = std::to_string(o.test_stride());
      fp["drop_first"] = std::to_string(o.drop_first());
      trainer.fingerprint(fp);
    }
    Progress progress(trainer.epochs(), o.progress() ? -1 : 0);
    auto r = fit(model, split.prep_train, trainer, [&](const EpochLog& l) { progress.update(l); });
    progress.finish();
    result = den_fit(o.method(), model, split);
    for (const auto& l : r.history) result->trace.push_back({l.seconds, l.loss});
    run["epochs"] = r.epochs;
    run["seconds"] = r.seconds;
    run["stop_reason"] = r.stop_reason;
    run["resumed_from"] = r.resumed_from;
  } else {
    TORCH_CHECK(!o.resume(), "den fit: --resume applies to den and rden; ", o.method(), " refits in one go");
    auto bo = BaselineOptions()
                  .n_c(o.n_c())
                  .seed(o.trainer().seed())
                  .seconds(o.trainer().seconds())
                  .max_iterations(o.trainer().epochs())
                  .f0(capture.f0)
                  .brdf(capture.brdf);
    const auto start = std::chrono::steady_clock::now();
    if (o.method() == "io") result = fit_io(split.obs_train, bo);
    else if (o.method() == "dsc") result = fit_dsc(split.obs_train, bo);
    else result = fit_acls(split.obs_train, bo);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (!result->trace.empty()) run["psnr_init_db"] = psnr_from_mse(result->trace.front().mse);
    run["epochs"] = result->iterations;
    run["seconds"] = seconds;
    run["stop_reason"] = result->stop_reason;
    run["resumed_from"] = 0;
  }
  auto j = metrics(*result, split, capture);
  j.update(run);
  j["data"] = capture.name;
  j["source"] = capture.source;
  j["method"] = o.method();
  j["n_c"] = o.n_c();
  j["n_points"] = capture.obs.n_p();
  j["n_images"] = capture.obs.m();
  j["n_test_images"] = static_cast<int64_t>(split.test.size());
  j["threads"] = at::get_num_threads();
  j["seed"] = o.trainer().seed();
  j["dtype"] = o.dtype() == torch::kFloat64 ? "float64" : "float32";
  j["n_s"] = capture.brdf.n_s();
  j["shadowing"] = capture.brdf.shadowing();
  j["fresnel"] = capture.brdf.fresnel();
  j["exact_shadowing"] = o.exact_shadowing();
  j["normal_noise_deg"] = o.normal_noise_deg();
  if (is_den(o.method())) j["light_holdout"] = o.trainer().light_holdout();
  if (!o.out().empty()) {
    write_text(out / "model.json", model_json(o, capture, o.method(), o.n_c()).dump(1));
    if (!is_den(o.method())) write_state(out / "fit.pt", *result);
    write_basis(out, *result);
    write_images(out, *result, capture, split);
    std::ostringstream trace;
    trace << "seconds,mse,rmse,psnr_db\n";
    trace.precision(9);
    for (const auto& t : result->trace)
      trace << t.seconds << "," << t.mse << "," << std::sqrt(t.mse) << "," << psnr_from_mse(t.mse) << "\n";
    write_text(out / "trace.csv", trace.str());
    write_text(out / "metrics.json", j.dump(1));
  }
  j["trace"] = nlohmann::json::array();
  for (const auto& t : result->trace) j["trace"].push_back({t.seconds, t.mse});
  return j;
}

nlohmann::json run_eval(const std::string& model_dir, const std::string& data) {
  const fs::path dir = model_dir;
  std::ifstream f(dir / "model.json");
  TORCH_CHECK(f.good(), "den eval: ", (dir / "model.json").string(), " is missing: not a den fit output folder");
  nlohmann::json m;
  try {
    f >> m;
  } catch (const std::exception& e) {
    TORCH_CHECK(false, "den eval: ", (dir / "model.json").string(), " is not valid JSON: ", e.what());
  }
  const std::string method = m.value("method", std::string("den"));
  const auto brdf = BrdfOptions().n_s(m.at("n_s")).n_t(m.at("n_t")).shadowing(m.at("shadowing")).fresnel(m.at("fresnel"));
  const std::string path = data.empty() ? m.at("data").get<std::string>() : data;
  auto capture = load_capture(path, CaptureOptions().drop_first(m.at("drop_first")).brdf(brdf).seed(m.at("seed")));
  const auto dtype = m.value("dtype", std::string("float32")) == "float64" ? torch::kFloat64 : torch::kFloat32;
  if (capture.obs.I.scalar_type() != dtype) capture = with_dtype(capture, dtype);
  const double noise = m.value("normal_noise_deg", 0.0);
  if (noise > 0) capture = perturb_normals(capture, noise, m.at("seed"));
  if (m.value("general_model", false)) capture = expand_colocated(capture);
  TORCH_CHECK(capture.obs.channels() == m.at("channels").get<int64_t>(), "den eval: ", path, " has ",
              capture.obs.channels(), " channels; the model was fitted to ", m.at("channels").get<int64_t>());
  auto split = split_capture(capture, m.at("test_stride"));
  std::unique_ptr<FittedSvbrdf> fit;
  if (is_den(method)) {
    auto model = make_model(m.at("n_c"), capture.obs.channels(), capture.brdf, m.at("f0"), 0,
                            m.value("exact_shadowing", false), dtype);
    load_model_state((dir / "checkpoint.pt").string(), model);
    fit = den_fit(method, model, split);
  } else {
    auto state = read_state(dir / "fit.pt");
    if (method == "io") fit = load_tabulated_fit("io", state);
    else if (method == "dsc") fit = load_dsc(state);
    else if (method == "acls") fit = load_acls(state);
    else TORCH_CHECK(false, "den eval: ", (dir / "model.json").string(), ": unknown method '", method, "'");
    TORCH_CHECK(fit->weights().size(0) == capture.obs.n_p(), "den eval: ", path, " has ", capture.obs.n_p(),
                " points; the fit in ", dir.string(), " has ", fit->weights().size(0));
  }
  auto j = metrics(*fit, split, capture);
  j["data"] = capture.name;
  j["source"] = capture.source;
  j["method"] = method;
  j["n_c"] = m.at("n_c");
  j["n_points"] = capture.obs.n_p();
  j["n_images"] = capture.obs.m();
  j["n_test_images"] = static_cast<int64_t>(split.test.size());
  return j;
}

}  // namespace den
