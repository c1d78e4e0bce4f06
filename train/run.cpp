#include <train/run.h>

#include <den/io/exr.h>
#include <den/io/png.h>
#include <train/checkpoint.h>
#include <train/ground_truth.h>
#include <train/progress.h>

#include <filesystem>
#include <fstream>

namespace den {
namespace fs = std::filesystem;
namespace {

struct Split {
  std::vector<int64_t> train, test;
  PreparedObservations prep_train, prep_test;
};

Split split_capture(const Capture& c, int64_t stride) {
  Split s;
  s.test = held_out_images(c.obs.m(), stride);
  s.train = other_images(c.obs.m(), s.test);
  TORCH_CHECK(!s.train.empty(), "no training images left after holding out every ", stride, "th image");
  s.prep_train = prepare(select_images(c.obs, s.train), c.brdf, c.source);
  if (!s.test.empty()) s.prep_test = prepare(select_images(c.obs, s.test), c.brdf, c.source);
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

/// I^ of `obs` with the given z, batched.
torch::Tensor render_all(Den& model, const torch::Tensor& z, const PreparedObservations& obs) {
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> parts;
  for (int64_t s = 0; s < obs.n_p(); s += 4096) {
    auto idx = torch::arange(s, std::min(obs.n_p(), s + 4096), torch::kInt64);
    parts.push_back(model->rp->forward(z.index_select(0, idx), obs.select(idx)));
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

nlohmann::json metrics(Den& model, const Split& s, const Capture& c) {
  auto z = encode_all(model, s.prep_train);
  auto rendered = render_all(model, z, s.prep_train);
  const double mse = mse_of(rendered, s.prep_train);
  nlohmann::json j = {{"psnr_db", psnr_from_mse(mse)}, {"rmse", std::sqrt(mse)},
                      {"error_breakdown", error_breakdown(rendered, s.prep_train)}};
  if (!s.test.empty()) {
    const double mse_test = mse_of(render_all(model, z, s.prep_test), s.prep_test);
    j["psnr_test_db"] = psnr_from_mse(mse_test);
    j["rmse_test"] = std::sqrt(mse_test);
  } else {
    j["psnr_test_db"] = nullptr;
    j["rmse_test"] = nullptr;
  }
  if (c.z_true.defined() && c.z_true.size(1) == model->options.n_c()) {
    auto m = match_bases(z, c.z_true, model->rp->B.detach(), c.B_true);
    // theta_h <= 20 degrees: the part of the NDF that every point of the built-in capture observes.
    auto sv = compare_svbrdf(z, model->rp->B.detach(), c.z_true, c.B_true, 20.0 * M_PI / 180.0);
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

void write_basis(const fs::path& dir, Den& model) {
  auto B = model->rp->B.detach().to(torch::kFloat64);
  check_finite_output(B, "the basis tables");
  const int64_t n_s = B.size(0) - 1, n_c = B.size(1), C = B.size(2);
  auto theta = ndf_sample_angles(n_s);
  auto q = specular_weights(n_s).view({n_s, 1, 1});
  auto ks = (B.narrow(0, 0, n_s) * q).sum(0);
  nlohmann::json j;
  j["n_s"] = n_s;
  j["n_c"] = n_c;
  j["channels"] = C;
  j["f0"] = model->options.f0();
  j["theta_h"] = std::vector<double>(theta.data_ptr<double>(), theta.data_ptr<double>() + n_s);
  j["note"] = "ndf[c][channel][k] at theta_h[k] = (pi/2)(k/n_s)^2, linear in sqrt(theta_h/(pi/2)) between samples; "
              "k_s = integral of (h.n) D dw; rho = k_d/pi + D S(i) S(o) F / (4 (i.n)(o.n))";
  for (int64_t c = 0; c < n_c; ++c) {
    nlohmann::json basis;
    for (int64_t col = 0; col < C; ++col) {
      auto d = B.narrow(0, 0, n_s).select(1, c).select(1, col).contiguous();
      basis["ndf"].push_back(std::vector<double>(d.data_ptr<double>(), d.data_ptr<double>() + n_s));
      basis["k_d"].push_back(B[n_s][c][col].item<double>());
      basis["k_s"].push_back(ks[c][col].item<double>());
    }
    j["bases"].push_back(basis);
  }
  write_text(dir / "basis.json", j.dump(1));
  std::ostringstream csv;
  csv << "k,theta_h";
  const char* names[] = {"r", "g", "b"};
  for (int64_t c = 0; c < n_c; ++c)
    for (int64_t col = 0; col < C; ++col) csv << ",D" << c << "_" << (C == 1 ? "y" : names[col]);
  csv << "\n";
  csv.precision(9);
  for (int64_t k = 0; k <= n_s; ++k) {
    if (k < n_s) csv << k << "," << theta[k].item<double>();
    else csv << "k_d,";
    for (int64_t c = 0; c < n_c; ++c)
      for (int64_t col = 0; col < C; ++col) csv << "," << B[k][c][col].item<double>();
    csv << "\n";
  }
  write_text(dir / "basis.csv", csv.str());
}

void write_images(const fs::path& dir, Den& model, const Capture& c, const Split& s) {
  if (c.height == 0) return;
  auto z = encode_all(model, s.prep_train);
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
    auto prep = prepare(select_images(c.obs, {j}), c.brdf, c.source);
    auto rendered = render_all(model, z, prep).select(1, 0);   // [n_p, C]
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

nlohmann::json model_json(const RunOptions& o, const Capture& c) {
  const auto& b = o.brdf();
  return {{"data", o.data()},      {"n_c", o.n_c()},          {"channels", c.obs.channels()},
          {"n_s", b.n_s()},        {"n_t", b.n_t()},          {"shadowing", b.shadowing()},
          {"fresnel", b.fresnel()}, {"colocated", c.brdf.colocated()}, {"f0", c.f0},
          {"test_stride", o.test_stride()}, {"drop_first", o.drop_first()}, {"seed", o.trainer().seed()}};
}

Den make_model(int64_t n_c, int64_t channels, const BrdfOptions& brdf, double f0, uint64_t seed) {
  torch::manual_seed(seed);  // the encoder's Glorot initialisation
  return Den(DenOptions(n_c, channels).brdf(brdf).f0(f0));
}
}  // namespace

nlohmann::json run_fit(const RunOptions& options) {
  auto capture =
      load_capture(options.data(), CaptureOptions().drop_first(options.drop_first()).brdf(options.brdf()).seed(options.trainer().seed()));
  auto o = options;
  if (o.n_c() <= 0) o.n_c(capture.z_true.defined() ? capture.z_true.size(1) : 9);
  auto split = split_capture(capture, o.test_stride());
  auto model = make_model(o.n_c(), capture.obs.channels(), capture.brdf, capture.f0, o.trainer().seed());
  auto train_obs = select_images(capture.obs, split.train);
  auto init = initialise_basis(train_obs, split.prep_train, o.n_c(), capture.f0,
                               InitOptions().method(o.init()).seed(o.trainer().seed()));
  model->set_basis(init.B);
  const double psnr_init = psnr_from_mse(evaluate_mse(model, split.prep_train));
  auto trainer = o.trainer();
  fs::path out = o.out();
  if (!o.out().empty()) {
    fs::create_directories(out);
    trainer.checkpoint((out / "checkpoint.pt").string()).resume(o.resume());
    auto fp = trainer.fingerprint();
    fp["init"] = o.init() == InitMethod::KMeans ? "kmeans" : "random";
    fp["test_stride"] = std::to_string(o.test_stride());
    fp["drop_first"] = std::to_string(o.drop_first());
    trainer.fingerprint(fp);
  }
  Progress progress(trainer.epochs(), o.progress() ? -1 : 0);
  auto result = fit(model, split.prep_train, trainer, [&](const EpochLog& l) { progress.update(l); });
  progress.finish();
  auto j = metrics(model, split, capture);
  j["data"] = capture.name;
  j["source"] = capture.source;
  j["method"] = o.init() == InitMethod::KMeans ? "den" : "rden";
  j["n_c"] = o.n_c();
  j["n_points"] = capture.obs.n_p();
  j["n_images"] = capture.obs.m();
  j["n_test_images"] = static_cast<int64_t>(split.test.size());
  j["epochs"] = result.epochs;
  j["seconds"] = result.seconds;
  j["stop_reason"] = result.stop_reason;
  j["resumed_from"] = result.resumed_from;
  j["psnr_init_db"] = psnr_init;
  j["threads"] = at::get_num_threads();
  j["seed"] = o.trainer().seed();
  if (!o.out().empty()) {
    write_text(out / "model.json", model_json(o, capture).dump(1));
    write_basis(out, model);
    write_images(out, model, capture, split);
    write_text(out / "metrics.json", j.dump(1));
  }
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
  const auto brdf = BrdfOptions().n_s(m.at("n_s")).n_t(m.at("n_t")).shadowing(m.at("shadowing")).fresnel(m.at("fresnel"));
  const std::string path = data.empty() ? m.at("data").get<std::string>() : data;
  auto capture = load_capture(path, CaptureOptions().drop_first(m.at("drop_first")).brdf(brdf).seed(m.at("seed")));
  TORCH_CHECK(capture.obs.channels() == m.at("channels").get<int64_t>(), "den eval: ", path, " has ",
              capture.obs.channels(), " channels; the model was fitted to ", m.at("channels").get<int64_t>());
  auto split = split_capture(capture, m.at("test_stride"));
  auto model = make_model(m.at("n_c"), capture.obs.channels(), capture.brdf, m.at("f0"), 0);
  load_model_state((dir / "checkpoint.pt").string(), model);
  auto j = metrics(model, split, capture);
  j["data"] = capture.name;
  j["source"] = capture.source;
  j["n_c"] = m.at("n_c");
  j["n_points"] = capture.obs.n_p();
  j["n_images"] = capture.obs.m();
  j["n_test_images"] = static_cast<int64_t>(split.test.size());
  return j;
}

}  // namespace den
