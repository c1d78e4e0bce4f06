// run_fit (train/app/run.h): the options resolved for the capture, the output folder claimed, the method's fit
// (train/app/fit_method.h), its metrics and report, and the outputs written.
#include <den/train/app/run.h>

#include <den/io/folder_lock.h>
#include <den/train/app/fit_method.h>
#include <den/train/app/fit_outputs.h>
#include <den/train/app/metrics.h>
#include <den/util/interrupt.h>

#include <filesystem>

namespace den {
namespace fs = std::filesystem;

const std::vector<std::string>& fit_methods() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> n;
    for (const auto& m : methods()) n.push_back(m.name);
    return n;
  }();
  return names;
}

namespace {
/// The options as the fit runs them: the start as the method means it (resolve_start: rden is DEN from a
/// random start), and n_c 0 as the method's default, else the capture's known count, else 9.
RunOptions resolved(const RunOptions& options, const Capture& capture) {
  auto o = options;
  const auto [method, init] = resolve_start(o.method(), o.init());
  o.method(method).init(init);
  const int64_t known = capture.z_true.defined()            ? capture.z_true.size(1)
                        : capture.material_weights.defined() ? capture.material_weights.size(1)
                                                             : 0;
  const int64_t by_method = method_info(o.method()).default_n_c;
  if (o.n_c() <= 0) o.n_c(by_method > 0 ? by_method : known > 0 ? known : 9);
  return o;
}

/// The output folder claimed for this process (den/io/folder_lock.h); nothing to claim without one, nor on the
/// ranks but 0 of a data-parallel fit (they never write there).
FolderLock claim_output(const RunOptions& o) {
  return o.out().empty() || !o.communicator().is_root() ? FolderLock() : FolderLock::acquire(o.out(), "den fit");
}

/// RunOptions::io_start's conditions, before anything loads.
void check_io_start(const RunOptions& o) {
  TORCH_CHECK(o.io_start() >= 0 || o.io_start() == kIoStartAuto, "den fit: --io-start must be auto or >= 0 (IO's ",
              "alternations before DEN; 0: none), got ", o.io_start());
  if (o.io_start() <= 0) return;  // (none, or auto: it applies where it can)
  TORCH_CHECK(o.method() == Method::Den && o.init() == InitMethod::KMeans, "den fit: --io-start starts DEN from ",
              "IO's tables after a k-means start; it does not apply to --method ", o.method(),
              o.init() == InitMethod::Random ? " with --init random" : "");
  TORCH_CHECK(!o.communicator().distributed(), "den fit: --io-start runs in one process (not under torchrun)");
}

/// The outputs into `out`, a failure said with what the folder still holds.
void write_fit_outputs(const fs::path& out, const RunOptions& o, const PreparedCapture& pc, const FittedSvbrdf& fit,
                       const nlohmann::json& metrics) {
  try {
    write_outputs(out, o, pc, fit, metrics);
  } catch (const c10::Error& e) {
    TORCH_CHECK(false, "den fit: writing the outputs to ", out.string(), " failed: ", e.what_without_backtrace(),
                ". Every file there is whole: each is written to a temporary and renamed into place only when "
                "complete, so those not yet replaced are the previous ones",
                method_info(o.method()).den ? ", and checkpoint.pt holds this fit (den fit --resume writes them again)"
                                            : "");
  }
}
}  // namespace

nlohmann::json run_fit(const RunOptions& options) {
  check_io_start(options);
  const auto lock = claim_output(options);  // before the capture loads: a second run refuses at once
  return run_fit(options, load_prepared_capture(options));
}

nlohmann::json run_fit(const RunOptions& options, const PreparedCapture& pc) {
  auto chosen = options;
  if (options.auto_terms())  // the terms select_terms chose for this capture
    chosen.n_c(options.n_c() > 0 ? options.n_c() : pc.options.n_c()).brdf(pc.capture.brdf).visibility(pc.options.visibility());
  const auto o = resolved(chosen, pc.capture);
  check_io_start(o);
  const fs::path out = o.out();
  const auto lock = claim_output(o);
  auto f = method_info(o.method()).den ? fit_den(o, pc, out) : fit_baseline(o, pc);
  if (!f.fit) {  // a rank but 0 of a data-parallel fit: rank 0 reports
    f.run["rank"] = o.communicator().rank();
    return f.run;
  }
  auto timings = pc.report.value("timings", nlohmann::json::object());
  timings.update(f.run["timings"]);
  PhaseClock clock(timings);
  auto j = fit_metrics(*f.fit, pc.split, pc.capture);
  clock.mark("metrics");
  j.update(f.run);
  if (stop_requested()) j["stopped_by"] = stop_reason_name();  // a baseline ended early at the request
  describe(j, pc.capture, pc.split, method_name(o.method()), o.n_c());
  describe_run(j, o, pc);
  j.update(pc.report);
  j["timings"] = timings;
  if (!o.out().empty()) {
    write_fit_outputs(out, o, pc, *f.fit, j);
    clock.mark("outputs");
    j["timings"] = timings;  // (metrics.json itself cannot hold the time it took to write)
  }
  j["trace"] = nlohmann::json::array();
  for (const auto& t : f.fit->trace) j["trace"].push_back({t.seconds, t.mse});
  return j;
}

}  // namespace den
