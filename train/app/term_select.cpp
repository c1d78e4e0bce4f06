#include <den/train/app/term_select.h>

#include <den/modules/den.h>
#include <den/modules/loss.h>
#include <den/train/init.h>
#include <den/train/tabulated_fit.h>
#include <den/train/trainer.h>

#include <algorithm>
#include <chrono>
#include <cmath>

namespace den {
namespace {

struct Terms {
  bool visibility = false, shadowing = true, fresnel = true, colocated = false;
  int64_t n_s = 90, n_c = 9;
};

nlohmann::json terms_json(const Terms& t) {
  return {{"visibility", t.visibility}, {"shadowing", t.shadowing}, {"fresnel", t.fresnel},
          {"colocated", t.colocated},   {"n_s", t.n_s},             {"n_c", t.n_c}};
}

/// `c` under the terms `t` (c is the capture as loaded, possibly a subsample of its points).
Capture under(const Capture& c, const Terms& t) {
  Capture r = c;
  if (!t.visibility) r.obs.V = torch::Tensor();
  if (c.brdf.colocated() && !t.colocated) r = expand_colocated(r);
  r.brdf = BrdfOptions(r.brdf).shadowing(t.shadowing).fresnel(t.fresnel).n_s(t.n_s);
  return r;
}

/// The capture's observations at the points `points` only.
Capture subsample(const Capture& c, const torch::Tensor& points) {
  Capture r;
  r.source = c.source;
  r.brdf = c.brdf;
  r.f0 = c.f0;
  auto rows = [&](const torch::Tensor& t) { return t.defined() ? t.index_select(0, points).contiguous() : t; };
  r.obs.I = rows(c.obs.I);
  r.obs.P = rows(c.obs.P);
  r.obs.L = rows(c.obs.L);
  r.obs.M = rows(c.obs.M);
  r.obs.V = rows(c.obs.V);
  return r;
}

struct Scorer {
  const Capture* sample;
  std::vector<int64_t> fit_images, validation_images;
  TermSelectOptions select;
  TrainerOptions trainer;
  uint64_t seed = 0;

  /// Validation RMSE of a short DEN fit under `t`.
  double operator()(const Terms& t) const {
    const auto c = under(*sample, t);
    const auto all = prepare(c.obs, c.brdf, c.source);
    const auto fit_obs = all.select_images(fit_images);
    const auto val = all.select_images(validation_images);
    torch::manual_seed(seed);
    Den model(TabulatedSvbrdf::neutral(t.n_c, c.obs.channels(), c.brdf, c.f0));
    model->to(fit_obs.dtype());
    model->set_basis(initialise_basis(fit_obs, t.n_c, c.f0, InitOptions().seed(seed)).B);
    fit(model, fit_obs, trainer);
    torch::NoGradGuard no_grad;
    const auto z = model->encode(fit_obs);
    const auto rendered = make_tabulated_fit("den", z, model->svbrdf())->render(val);
    return std::sqrt(reconstruction_loss(rendered, val).item<double>());
  }
};

/// The training images (the held-out ones take part in neither the fits nor the validation) split into the
/// scorer's fit images and its validation images (one in validation_stride, rotated).
void split_images(const Capture& capture, const RunOptions& options, const TermSelectOptions& select, Scorer& score) {
  const int64_t m = capture.obs.m();
  const auto train = other_images(m, held_out_images(m, options.test_stride(), options.test_split()));
  const auto validating = held_out_images(static_cast<int64_t>(train.size()), select.validation_stride(), "rotated");
  for (size_t k = 0; k < train.size(); ++k)  // validating is ascending: a binary search, not a scan
    (std::binary_search(validating.begin(), validating.end(), static_cast<int64_t>(k))
         ? score.validation_images
         : score.fit_images)
        .push_back(train[k]);
  TORCH_CHECK(!score.validation_images.empty() && !score.fit_images.empty(), "den fit --terms auto: ",
              capture.source, " has too few training images (", train.size(), ") to hold one in ",
              select.validation_stride(), " out for validation");
}

/// The capture at `select.points()` of its points drawn at random (seeded), in ascending order.
Capture sample_points(const Capture& capture, const TermSelectOptions& select, uint64_t seed) {
  auto gen = at::detail::createCPUGenerator(seed);
  const int64_t n_p = capture.obs.n_p();
  const auto points = std::get<0>(
      torch::randperm(n_p, gen, torch::kInt64).slice(0, 0, std::min(select.points(), n_p)).sort());
  return subsample(capture, points);
}

/// The full model the search starts from: every term on (visibility where the capture has it), the general form.
Terms full_terms(const Capture& capture, const RunOptions& options) {
  Terms t;
  t.visibility = capture.obs.V.defined();
  t.shadowing = t.fresnel = true;
  t.colocated = false;
  t.n_s = options.brdf().n_s();
  // The given n_c, else the capture's known number of materials (as den fit resolves it), else 9.
  t.n_c = options.n_c() > 0                  ? options.n_c()
          : capture.z_true.defined()           ? capture.z_true.size(1)
          : capture.material_weights.defined() ? capture.material_weights.size(1)
                                               : 9;
  return t;
}

}  // namespace

TermChoice select_terms(const Capture& capture, const RunOptions& options, const TermSelectOptions& select) {
  const auto start = std::chrono::steady_clock::now();
  const uint64_t seed = options.trainer().seed();
  Scorer score;
  split_images(capture, options, select, score);
  const auto sample = sample_points(capture, select, seed);
  score.sample = &sample;
  score.seed = seed;
  score.select = select;
  score.trainer = TrainerOptions(options.trainer()).epochs(select.epochs()).seconds(0).plateau_epochs(0)
                      .checkpoint("").resume(false);

  Terms t = full_terms(capture, options);
  TermChoice choice;
  auto candidates = nlohmann::json::array();
  auto run = [&](const Terms& c, const std::string& step) {
    const auto t0 = std::chrono::steady_clock::now();
    const double rmse = score(c);
    candidates.push_back({{"step", step}, {"terms", terms_json(c)}, {"rmse_validation", rmse},
                          {"seconds", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()}});
    return rmse;
  };
  double best = run(t, "full model");
  // Keep the simpler model when it scores within the tolerance of the best seen so far: the total loss of
  // accuracy over all steps is bounded by the tolerance.
  auto try_simpler = [&](Terms simpler, const std::string& step) {
    const double rmse = run(simpler, step);
    const bool keep = rmse <= (1.0 + select.tolerance()) * best;
    candidates.back()["accepted"] = keep;
    if (keep) {
      t = simpler;
      best = std::min(best, rmse);
    }
  };
  if (t.visibility) try_simpler([&] { auto s = t; s.visibility = false; return s; }(), "visibility off");
  try_simpler([&] { auto s = t; s.shadowing = false; return s; }(), "shadowing off");
  if (!capture.brdf.colocated()) try_simpler([&] { auto s = t; s.fresnel = false; return s; }(), "Fresnel off");
  if (capture.brdf.colocated()) try_simpler([&] { auto s = t; s.colocated = true; s.fresnel = false; return s; }(),
                                            "co-located reduction");
  for (int64_t n_s : select.n_s_candidates())
    if (n_s < t.n_s) try_simpler([&] { auto s = t; s.n_s = n_s; return s; }(), "n_s " + std::to_string(n_s));
  for (int64_t n_c : select.n_c_candidates())
    if (n_c < t.n_c) try_simpler([&] { auto s = t; s.n_c = n_c; return s; }(), "n_c " + std::to_string(n_c));

  choice.capture = under(capture, t);
  choice.options = RunOptions(options).n_c(t.n_c).brdf(choice.capture.brdf).visibility(t.visibility);
  choice.report = {
      {"chosen", terms_json(t)},
      {"candidates", candidates},
      {"rule", "from the full model, drop each term (visibility, S, F, the co-located form) and lower n_s and n_c "
               "in turn when the validation RMSE stays within " + std::to_string(select.tolerance()) +
               " of the best; each candidate a DEN fit of " + std::to_string(select.epochs()) + " epochs on " +
               std::to_string(sample.obs.n_p()) + " points, validated on " +
               std::to_string(score.validation_images.size()) + " training images it did not see"},
      {"validation_images", score.validation_images},
      {"seconds", std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count()}};
  return choice;
}

}  // namespace den
