#include <den/train/app/saved_model.h>

#include <den/export/gltf_writer.h>
#include <den/io/files.h>
#include <den/train/app/fit_method.h>
#include <den/train/app/fit_outputs.h>
#include <den/train/app/metrics.h>
#include <den/train/app/outputs.h>
#include <den/train/app/shadow_refine.h>
#include <den/train/checkpoint.h>
#include <den/train/options_json.h>

#include <filesystem>
#include <fstream>
#include <functional>

namespace den {
namespace fs = std::filesystem;

RunOptions saved_run_options(const nlohmann::json& m) {
  for (const char* key : {"n_s", "n_t", "shadowing", "fresnel", "drop_first", "seed", "test_stride", "channels", "n_c"})
    m.at(key);  // (a missing one throws, naming it)
  auto o = m.get<RunOptions>();
  auto brdf = m.get<BrdfOptions>();
  o.brdf(brdf.colocated(BrdfOptions().colocated()));
  o.trainer().seed(m.at("seed").get<uint64_t>());
  if (!m.contains("test_split")) o.test_split("stride");
  return o;
}

namespace {
nlohmann::json read_model_json(const fs::path& dir) {
  std::ifstream f(dir / "model.json");
  TORCH_CHECK(f.good(), "den: ", (dir / "model.json").string(), " is missing: not a den fit output folder");
  nlohmann::json m;
  try {
    f >> m;
  } catch (const std::exception& e) {
    TORCH_CHECK(false, "den: ", (dir / "model.json").string(), " is not valid JSON: ", e.what());
  }
  return m;
}

/// saved_run_options, its refusals naming `where` (the model.json).
RunOptions saved_options(const nlohmann::json& m, const std::string& where) {
  try {
    return saved_run_options(m);
  } catch (const nlohmann::json::exception& e) {
    TORCH_CHECK(false, "den: ", where, ": a field is missing or of the wrong type: ", e.what());
  } catch (const c10::Error& e) {
    TORCH_CHECK(false, "den: ", where, ": ", e.what_without_backtrace());
  }
}

/// The fit a den fit --out folder holds, as its model.json (`o`, `m`) describes it: DEN's model from
/// checkpoint.pt, and fit.pt for a baseline or DEN's refined weights.
std::unique_ptr<FittedSvbrdf> load_fit(const fs::path& dir, const RunOptions& o, const nlohmann::json& m,
                                       const PreparedCapture& pc) {
  const auto& method = method_info(o.method());
  if (method.den) {
    auto model = make_model(o.n_c(), pc.capture, 0, o.exact_shadowing(), o.dtype());
    load_model_state((dir / "checkpoint.pt").string(), model);  // refusals name it; load_saved_model adds model.json
    if (!m.value("refined_weights", false)) return den_result(method.name, model, pc.split);
  }
  auto state = read_state(dir / "fit.pt");
  std::unique_ptr<FittedSvbrdf> fit;
  try {
    fit = method.load(method.name, state);  // DEN: its refined weights
  } catch (const c10::Error& e) {
    TORCH_CHECK(false, "den: ", (dir / "fit.pt").string(), " does not hold the ", method.name, " fit ",
                (dir / "model.json").string(), " describes: ", e.what_without_backtrace());
  }
  TORCH_CHECK(fit->weights().size(0) == pc.capture.obs.n_p(), "den: ", pc.capture.source, " has ",
              pc.capture.obs.n_p(), " points; the fit in ", dir.string(), " has ", fit->weights().size(0));
  return fit;
}

/// The capture a saved model was fitted to, loaded and split as for the fit (s.options and s.model: its
/// model.json). `horizons(n_p)` gives the fit's shadow horizons when model.json says it has them
/// (train/app/shadow_refine.h).
void load_model_capture(SavedModel& s, const std::string& data, const std::string& where,
                        const std::function<ShadowHorizons(int64_t)>& horizons) {
  const auto& m = s.model;
  const auto& o = s.options;
  try {
    s.data = data.empty() ? m.at("data").get<std::string>() : data;
    auto& pc = s.capture;
    pc.capture = adjust_capture(load_capture(s.data, capture_options(o)), o.dtype(), o.normal_noise_deg(),
                                o.general_model(), o.trainer().seed());
    TORCH_CHECK(pc.capture.obs.channels() == m.at("channels").get<int64_t>(), "den: ", s.data, " has ",
                pc.capture.obs.channels(), " channels; the model was fitted to ", m.at("channels").get<int64_t>());
    if (m.value("shadow_horizons", false)) {  // the fit's V: the height field's with its horizons
      const auto h = horizons(pc.capture.obs.n_p());
      TORCH_CHECK(pc.capture.obs.V.defined() && pc.capture.light_dirs.defined(), "den: ", where, " says the fit has "
                  "shadow horizons, but ", s.data, " gives no height-field visibility to apply them to");
      pc.capture.obs.V = h.visibility(pc.capture.light_dirs, pc.capture.obs.V);
      pc.shadow_horizons = h;
    }
    pc.split = split_capture(pc.capture, o.test_stride(), o.test_split(),
                             m.value("excluded_images", std::vector<int64_t>{}));
  } catch (const nlohmann::json::exception& e) {
    TORCH_CHECK(false, "den: ", where, ": a field is missing or of the wrong type: ", e.what());
  } catch (const c10::Error& e) {  // a value of model.json the capture refuses: name model.json too
    TORCH_CHECK(false, "den: ", where, ": the capture it describes cannot be loaded as it says: ",
                e.what_without_backtrace());
  }
}

/// A den export (train/app/export.h): the fit's state and its model.json, from DEN_svbrdf.
SavedModel load_exported_model(const std::string& path, const std::string& data) {
  auto asset = read_den_glb(path);
  const auto& d = asset.den;
  TORCH_CHECK(d.is_object() && d.value("format", std::string()) == "den-svbrdf" && d.value("version", 0) == 1 &&
                  d.contains("model") && d.contains("data"),
              "den: ", path, ": DEN_svbrdf.data is not a den export (expected format \"den-svbrdf\", version 1, ",
              "with model and data)");
  SavedModel s;
  s.dir = path;
  s.model = d.at("model");
  const std::string where = path + ": DEN_svbrdf.data.model";
  s.options = saved_options(s.model, where);
  load_model_capture(s, data.empty() ? d.at("data").get<std::string>() : data, where, [&](int64_t n_p) {
    const auto& e = asset.den_tensors["shadow_horizons"];
    const auto& set = asset.den_tensors["shadow_horizons_set"];
    TORCH_CHECK(e.defined() && set.defined(), "den: ", path, ": DEN_svbrdf says the fit has shadow horizons but ",
                "holds no 'shadow_horizons' and 'shadow_horizons_set'");
    return checked_horizons(ShadowHorizons{e.to(torch::kFloat64), set}, n_p, path + ": DEN_svbrdf");
  });
  std::map<std::string, torch::Tensor> state;
  for (const auto& [key, t] : asset.den_tensors)
    if (key.rfind("state.", 0) == 0) state[key.substr(6)] = t;
  s.fit = load_tabulated_fit(method_name(s.options.method()), state);
  const auto& points = asset.den_tensors["points"];
  const auto& c = s.capture.capture;
  TORCH_CHECK(points.defined() && c.pixel_index.defined() && points.numel() == c.pixel_index.numel() &&
                  torch::equal(points, c.pixel_index.to(torch::kInt64)),
              "den: ", path, ": the export's points (", points.defined() ? points.numel() : 0, ") are not the points of ",
              s.data, " (", c.obs.n_p(), "): the capture changed since the export");
  return s;
}
}  // namespace

SavedModel load_saved_model(const std::string& model_dir, const std::string& data) {
  if (lower_extension(model_dir) == "glb") return load_exported_model(model_dir, data);
  const fs::path dir = model_dir;
  TORCH_CHECK(fs::is_directory(dir), "den: model folder ", dir.string(), " does not exist (expected a den fit --out ",
              "folder or a den export .glb)");
  const std::string where = (dir / "model.json").string();
  SavedModel s;
  s.dir = model_dir;
  s.model = read_model_json(dir);
  s.options = saved_options(s.model, where);
  load_model_capture(s, data, where, [&](int64_t n_p) {
    return read_shadow_horizons((dir / "shadow_horizons.pt").string(), n_p);
  });
  try {
    s.fit = load_fit(dir, s.options, s.model, s.capture);
  } catch (const nlohmann::json::exception& e) {
    TORCH_CHECK(false, "den: ", where, ": a field is missing or of the wrong type: ", e.what());
  } catch (const c10::Error& e) {  // a value of model.json the model refuses (n_c 0, ...): name model.json
    const std::string what = e.what_without_backtrace();
    if (what.find(where) != std::string::npos) throw;
    TORCH_CHECK(false, "den: ", where, ": the fit it describes cannot be loaded: ", what);
  }
  return s;
}

nlohmann::json run_eval(const std::string& model_dir, const std::string& data) {
  auto s = load_saved_model(model_dir, data);
  auto j = fit_metrics(*s.fit, s.capture.split, s.capture.capture);
  describe(j, s.capture.capture, s.capture.split, method_name(s.options.method()), s.options.n_c());
  return j;
}

}  // namespace den
