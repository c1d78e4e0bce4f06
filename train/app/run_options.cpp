#include <den/train/app/run_options.h>

#include <den/train/options_json.h>

namespace den {

void to_json(nlohmann::json& j, const Method& m) { j = method_name(m); }
void from_json(const nlohmann::json& j, Method& m) { m = parse_method(j.get<std::string>(), "method"); }

void to_json(nlohmann::json& j, const InitMethod& m) { j = m == InitMethod::Random ? "random" : "kmeans"; }
void from_json(const nlohmann::json& j, InitMethod& m) {
  const auto name = j.get<std::string>();
  TORCH_CHECK(name == "kmeans" || name == "random", "init must be kmeans or random, got '", name, "'");
  m = name == "random" ? InitMethod::Random : InitMethod::KMeans;
}

namespace {
/// RunOptions::dtype by name.
std::string run_dtype_name(torch::ScalarType t) { return t == torch::kFloat64 ? "float64" : "float32"; }

torch::ScalarType parse_run_dtype(const std::string& name) {
  TORCH_CHECK(name == "float32" || name == "float64", "dtype must be float32 or float64, got '", name, "'");
  return name == "float64" ? torch::kFloat64 : torch::kFloat32;
}

// RunOptions' fields but dtype and io_start (their JSON is not their C++ value), named once.
template <typename Visit>
void run_fields(RunOptions& o, Visit&& visit) {
  visit("data", o.data());
  visit("method", o.method());
  visit("n_c", o.n_c());
  visit("init", o.init());
  visit("test_stride", o.test_stride());
  visit("test_split", o.test_split());
  visit("keep_faulty_images", o.keep_faulty_images());
  visit("auto_terms", o.auto_terms());
  visit("drop_first", o.drop_first());
  visit("brdf", o.brdf());
  visit("trainer", o.trainer());
  visit("exact_shadowing", o.exact_shadowing());
  visit("normal_noise_deg", o.normal_noise_deg());
  visit("general_model", o.general_model());
  visit("texture_size", o.texture_size());
  visit("visibility", o.visibility());
  visit("shadow_horizons", o.shadow_horizons());
  visit("refine_weights", o.refine_weights());
  visit("all_images", o.all_images());
}
}  // namespace

void to_json(nlohmann::json& j, const RunOptions& options) {
  auto o = options;
  j = nlohmann::json::object();
  run_fields(o, [&](const char* key, const auto& field) { j[key] = field; });
  j["dtype"] = run_dtype_name(o.dtype());
  j["io_start"] = o.io_start() == kIoStartAuto ? nlohmann::json("auto") : nlohmann::json(o.io_start());
}

void from_json(const nlohmann::json& j, RunOptions& o) {
  TORCH_CHECK(j.is_object(), "RunOptions: expected a JSON object, got ", j.dump());
  run_fields(o, [&](const char* key, auto& field) { read_field(j, key, field); });
  if (j.contains("dtype")) o.dtype(parse_run_dtype(j.at("dtype").get<std::string>()));
  if (j.contains("io_start")) {
    const auto& v = j.at("io_start");
    o.io_start(v.is_string() && v.get<std::string>() == "auto" ? kIoStartAuto : v.get<int64_t>());
  }
}

}  // namespace den
