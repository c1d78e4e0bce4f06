#include <den/train/app/prepared_capture.h>

#include <den/train/app/faulty_images.h>
#include <den/train/app/phase_clock.h>
#include <den/train/app/shadow_refine.h>
#include <den/train/app/term_select.h>

#include <iostream>
#include <sstream>

namespace den {

CaptureOptions capture_options(const RunOptions& o) {
  return CaptureOptions()
      .drop_first(o.drop_first())
      .brdf(o.brdf())
      .seed(o.trainer().seed())
      .texture_size(o.texture_size())
      .visibility(o.visibility());
}

Capture adjust_capture(Capture capture, torch::ScalarType dtype, double noise_deg, bool general, uint64_t seed) {
  TORCH_CHECK(dtype == torch::kFloat32 || dtype == torch::kFloat64, "den fit: dtype must be float32 or float64");
  if (capture.obs.I.scalar_type() != dtype) capture = with_dtype(capture, dtype);
  if (noise_deg > 0) capture = perturb_normals(capture, noise_deg, seed);
  if (general) capture = expand_colocated(capture);
  return capture;
}

nlohmann::json excluded_images(const RunOptions& o, const PreparedCapture& pc) {
  auto excluded = nlohmann::json::array();
  if (!o.keep_faulty_images() && pc.report.contains("faulty_images"))
    for (const auto& f : pc.report["faulty_images"]["images"]) excluded.push_back(f["index"]);
  return excluded;
}

namespace {
/// A capture must hold something to fit: some valid observation, and some valid observation with light on it.
/// Otherwise den fit refuses, saying how many observations were masked and why, instead of "fitting" nothing
/// (an RMSE of 0 over no values, outputs of an untrained model).
void check_observable(const Capture& c) {
  const auto& o = c.obs;
  const int64_t total = o.M.numel(), valid = o.M.sum().item<int64_t>();
  if (valid == 0) {
    std::ostringstream why;
    why << c.source << ": no valid observation: all " << total << " (" << o.n_p() << " points x " << o.m()
        << " images) are masked";
    if (c.saturated.defined() && c.saturated.numel() == total) {
      const int64_t saturated = c.saturated.sum().item<int64_t>();
      if (saturated > 0) why << "; " << saturated << " of them saturated (a channel at or above the saturation level)";
    }
    const int64_t below = (o.P.select(2, 0) <= kMinDmCosine).sum().item<int64_t>();
    if (below > 0) why << "; " << below << " with the light at or below the horizon (i.n <= " << kMinDmCosine << ")";
    TORCH_CHECK(false, why.str());
  }
  auto lit = (o.L.expand_as(o.I) > 0).any(2) & o.M;
  if (o.V.defined()) lit &= o.V > 0;
  TORCH_CHECK(lit.any().item<bool>(), c.source, ": no valid observation is lit: the irradiance L",
              o.V.defined() ? " times the visibility V" : "", " is zero at all ", valid,
              " valid observations, so there is no reflectance to fit");
}

/// Find faulty images (train/app/faulty_images.h), say so on stderr, and leave them out unless kept.
void screen_images(PreparedCapture& pc) {
  const auto& o = pc.options;
  const auto options = FaultyImageOptions().seed(o.trainer().seed());
  const auto faulty = find_faulty_images(pc.capture, pc.split, options);
  pc.report["faulty_images"] = faulty_images_json(faulty, pc.capture, pc.split, options, o.keep_faulty_images());
  if (faulty.images.empty()) return;
  std::cerr << "den: " << faulty.images.size() << " of " << pc.capture.obs.m() << " images of "
            << pc.capture.source << " are faulty (robust z of their median misfit above " << options.threshold()
            << "):";
  for (int64_t j : faulty.images) std::cerr << " " << pc.capture.image_names.at(j) << " (z " << faulty.z[j] << ")";
  std::cerr << (o.keep_faulty_images() ? "; kept (--keep-faulty-images)\n"
                                       : "; left out of training and scoring (--keep-faulty-images keeps them)\n");
  if (!o.keep_faulty_images()) pc.split = exclude_images(pc.split, faulty.images, pc.capture.source);
}

/// Horizon maps where the height field misses shadows (train/app/shadow_refine.h): adopted, they set the
/// capture's V and the split is prepared again with it.
void refine_capture_shadows(PreparedCapture& pc) {
  const auto& o = pc.options;
  auto r = refine_shadows(pc.capture, pc.split, ShadowRefineOptions().seed(o.trainer().seed()));
  pc.report["shadow_horizons"] = r.report();
  if (!r.adopted) return;
  pc.capture.obs.V = r.V.to(pc.capture.obs.V.scalar_type());
  pc.shadow_horizons = std::move(r.horizons);
  pc.split = split_capture(pc.capture, o.test_stride(), o.test_split(),
                           excluded_images(o, pc).get<std::vector<int64_t>>());
}

/// With auto_terms: the terms chosen for the capture (train/app/term_select.h), into pc.capture and pc.options.
void choose_terms(PreparedCapture& pc) {
  auto choice = select_terms(pc.capture, pc.options);
  pc.report["terms"] = choice.report;
  pc.capture = std::move(choice.capture);
  pc.options = choice.options;
}

}  // namespace

PreparedCapture prepare_capture(Capture loaded, const RunOptions& o) {
  check_observable(loaded);
  PreparedCapture pc;
  PhaseClock clock(pc.report["timings"]);
  pc.capture = adjust_capture(std::move(loaded), o.dtype(), o.normal_noise_deg(), o.general_model(),
                              o.trainer().seed());
  pc.options = o;
  clock.mark("adjust");
  if (o.auto_terms()) {
    choose_terms(pc);
    clock.mark("terms");
  }
  pc.split = split_capture(pc.capture, o.test_stride(), o.test_split());
  clock.mark("split");
  screen_images(pc);
  clock.mark("faulty_images");
  if (o.shadow_horizons()) {
    refine_capture_shadows(pc);
    clock.mark("shadow_horizons");
  }
  return pc;
}

PreparedCapture load_prepared_capture(const RunOptions& o) {
  nlohmann::json timings;
  PhaseClock clock(timings);
  auto capture = load_capture(o.data(), capture_options(o));
  clock.mark("load");
  auto pc = prepare_capture(std::move(capture), o);
  pc.report["timings"].update(timings);
  return pc;
}

}  // namespace den
