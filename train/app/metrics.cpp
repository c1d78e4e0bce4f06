#include <den/train/app/metrics.h>

#include <den/modules/loss.h>
#include <den/train/app/metric_sums.h>
#include <den/train/app/ground_truth.h>
#include <den/train/app/material_truth.h>
#include <den/train/app/truth_render.h>

#include <algorithm>
#include <cmath>

namespace den {
namespace {

/// One entry per image of `images` (capture indices, in obs's image order): which images the model fits worst.
void add_per_image(nlohmann::json& out, const MetricSums& s, int64_t channels, const std::vector<int64_t>& images,
                   const char* split) {
  for (size_t k = 0; k < images.size(); ++k) {
    const double count = static_cast<double>(s.image_valid[k] * channels);
    const double mse = s.image_mse(k, channels);
    out.push_back({{"image", images[k]}, {"split", split}, {"n_values", static_cast<int64_t>(count)},
                   {"rmse", std::sqrt(mse)},
                   {"psnr_db", count > 0 ? nlohmann::json(psnr_from_mse(mse)) : nlohmann::json()}});
  }
}

nlohmann::json breakdown_of(const MetricSums& s, int64_t channels) {
  const double n_valid = static_cast<double>(s.n_valid), n_dark = static_cast<double>(s.n_dark);
  const double rest_mse = (s.sse - s.dark_sse) / std::max(1.0, (n_valid - n_dark) * static_cast<double>(channels));
  return {{"shadow_like_fraction", n_dark / std::max(1.0, n_valid)},
          {"shadow_like_sse_share", s.sse > 0 ? s.dark_sse / s.sse : 0.0},
          {"psnr_without_shadow_like_db", psnr_from_mse(rest_mse)}};
}

nlohmann::json ground_truth_metrics(const FittedSvbrdf& fit, const Capture& c) {
  auto state = fit.state();
  // The comparison is row by row: it needs the truth's n_c and n_s (--model auto may choose others).
  if (!c.z_true.defined() || c.z_true.size(1) != fit.n_c() || !state.count("B") ||
      state.at("B").size(0) != c.B_true.size(0))
    return nullptr;
  auto z = fit.weights();
  auto m = match_bases(z, c.z_true, state.at("B"), c.B_true);
  // theta_h <= 20 degrees: the part of the NDF that every point of the built-in capture observes.
  auto sv = compare_svbrdf(z, state.at("B"), c.z_true, c.B_true, 20.0 * M_PI / 180.0);
  return {{"basis_z_mae", m.z_mae},          {"basis_kd_rel_err", m.kd_rel_err},
          {"basis_ks_rel_err", m.ks_rel_err}, {"point_kd_rel_err", sv.kd_rel_err},
          {"point_ndf_rel_err", sv.ndf_rel_err}};
}
}  // namespace

nlohmann::json error_breakdown(const torch::Tensor& rendered, const PreparedObservations& obs) {
  return breakdown_of(metric_sums(rendered, obs), obs.channels());
}

nlohmann::json fit_metrics(const FittedSvbrdf& fit, const CaptureSplit& s, const Capture& c) {
  const int64_t C = s.prep_train.channels();
  const auto train = metric_sums(fit.render(s.prep_train), s.prep_train);
  const double mse = train.mse(C);
  nlohmann::json j = {{"psnr_db", psnr_from_mse(mse)}, {"rmse", std::sqrt(mse)}, {"error_breakdown", breakdown_of(train, C)}};
  nlohmann::json per_image = nlohmann::json::array();
  add_per_image(per_image, train, C, s.train, "train");
  j["psnr_test_db"] = nullptr;
  j["rmse_test"] = nullptr;
  if (!s.test.empty()) {
    const auto test = metric_sums(fit.render(s.prep_test), s.prep_test);
    add_per_image(per_image, test, C, s.test, "test");
    const double mse_test = test.mse(C);
    j["psnr_test_db"] = psnr_from_mse(mse_test);
    j["rmse_test"] = std::sqrt(mse_test);
  }
  // Every image up to kPerImageListed of them; beyond, the kPerImageListed worst (metrics.json stays a few
  // hundred KB, where a million images' entries would take over a hundred MB), and per_image_listed says so.
  constexpr size_t kPerImageListed = 4096;
  if (per_image.size() > kPerImageListed) {
    std::vector<nlohmann::json> all(per_image.begin(), per_image.end());
    std::nth_element(all.begin(), all.begin() + kPerImageListed, all.end(),
                     [](const nlohmann::json& a, const nlohmann::json& b) { return a.at("rmse") > b.at("rmse"); });
    j["per_image_listed"] = "the " + std::to_string(kPerImageListed) + " of " + std::to_string(all.size()) +
                            " images with the highest RMSE";
    per_image = nlohmann::json(std::vector<nlohmann::json>(all.begin(), all.begin() + kPerImageListed));
  }
  std::sort(per_image.begin(), per_image.end(),
            [](const nlohmann::json& a, const nlohmann::json& b) { return a.at("image") < b.at("image"); });
  j["per_image"] = std::move(per_image);
  auto truth = ground_truth_metrics(fit, c);
  if (!truth.is_null()) j["ground_truth"] = truth;
  auto materials = material_metrics(fit, c);
  if (!materials.is_null()) {
    j["material_accuracy"] = materials["material_accuracy"];
    j["ndf_rel_err"] = materials["ndf_rel_err"];
    j["ground_truth_materials"] = materials;
    // The true materials on the same observations: the ceiling a fit can reach (train/app/truth_render.h).
    j["ground_truth_render"] = ground_truth_render_metrics(c, s);
  }
  if (!c.report.is_null()) {
    auto report = c.report;
    report.erase("under_observed_texel_list");  // the list goes to capture.json
    j["capture"] = report;
  }
  return j;
}

}  // namespace den
