#include <den/train/app/fit_outputs.h>

#include <den/modules/kernel_isa.h>
#include <den/train/app/outputs.h>
#include <den/train/app/shadow_refine.h>
#include <den/train/options_json.h>
#include <den/util/blas.h>

#include <cstdlib>

namespace den {
namespace {
/// How OpenMP's threads wait in this process, as libgomp read it at load (the den command sets
/// GOMP_SPINCOUNT=1000 unless the user chose: examples/launcher/den_launcher.cpp).
std::string openmp_wait() {
  const char* p = std::getenv("OMP_WAIT_POLICY");
  if (p && *p) return std::string("OMP_WAIT_POLICY=") + p;
  const char* c = std::getenv("GOMP_SPINCOUNT");
  if (c && *c) return std::string("GOMP_SPINCOUNT=") + c;
  return "libgomp default";
}
}  // namespace

void describe(nlohmann::json& j, const Capture& c, const CaptureSplit& s, const std::string& method, int64_t n_c) {
  j["data"] = c.name;
  j["source"] = c.source;
  j["method"] = method;
  j["n_c"] = n_c;
  j["n_points"] = c.obs.n_p();
  j["n_images"] = c.obs.m();
  j["n_test_images"] = static_cast<int64_t>(s.test.size());
  j["n_train_images"] = static_cast<int64_t>(s.train.size());
}

void describe_run(nlohmann::json& j, const RunOptions& o, const PreparedCapture& pc) {
  j["threads"] = at::get_num_threads();
  j["world_size"] = o.communicator().world_size();
  j["openmp_wait"] = openmp_wait();
  j["blas_core"] = blas_core();
  j["kernel_isa"] = kernel_isa_name(kernel_isa());
  const nlohmann::json run = o;
  j["seed"] = o.trainer().seed();
  j.update(pick(run, {"dtype", "exact_shadowing", "normal_noise_deg", "test_split"}));
  j.update(pick(pc.capture.brdf, {"n_s", "shadowing", "fresnel"}));
  j["visibility"] = o.visibility() && pc.capture.obs.V.defined();
}

nlohmann::json model_json(const RunOptions& o, const PreparedCapture& pc) {
  const nlohmann::json run = o;
  auto m = pick(run, {"data", "method", "n_c", "test_stride", "drop_first", "dtype", "exact_shadowing",
                      "normal_noise_deg", "general_model", "texture_size", "visibility", "test_split"});
  m["seed"] = o.trainer().seed();
  m.update(nlohmann::json(pc.capture.brdf));  // n_s, n_t, shadowing, fresnel, colocated
  m["channels"] = pc.capture.obs.channels();
  m["f0"] = pc.capture.f0;
  m["excluded_images"] = excluded_images(o, pc);
  m["shadow_horizons"] = pc.shadow_horizons.elevation.defined();
  return m;
}

void write_outputs(const std::filesystem::path& out, const RunOptions& o, const PreparedCapture& pc,
                   const FittedSvbrdf& fit, const nlohmann::json& metrics) {
  auto model = model_json(o, pc);
  // DEN's weights refined after training are not the encoder's: fit.pt holds them (train/refine_weights.h).
  const bool den = method_info(o.method()).den;
  const bool refined = den && metrics.contains("refine_weights") && metrics["refine_weights"].value("adopted", false);
  model["refined_weights"] = refined;
  write_text(out / "model.json", model.dump(1));
  if (!den || refined) write_state(out / "fit.pt", fit);
  write_basis(out, fit);
  write_images(out, fit, pc.capture, pc.split, o.all_images());
  write_trace(out / "trace.csv", fit);
  if (!pc.capture.report.is_null()) write_text(out / "capture.json", pc.capture.report.dump(1));
  if (pc.shadow_horizons.elevation.defined())
    write_shadow_horizons((out / "shadow_horizons.pt").string(), pc.shadow_horizons);
  write_text(out / "metrics.json", metrics.dump(1));
}

}  // namespace den
