#include <den/train/app/truth_render.h>

#include <den/train/app/metric_sums.h>

#include <den/modules/loss.h>
#include <den/synth/materials.h>

#include <algorithm>

namespace den {
namespace {

/// Unit wi, wo [k, 3] float64 in the local frame from the cosines [k, 4] (i.n, o.n, h.n, i.h) or [k, 1] (i.n).
std::pair<torch::Tensor, torch::Tensor> directions_from_cosines(const torch::Tensor& cos) {
  auto ci = cos.select(1, 0).clamp(0.0, 1.0);
  auto si = (1.0 - ci * ci).clamp_min(0.0).sqrt();
  auto wi = torch::stack({si, torch::zeros_like(ci), ci}, 1);
  if (cos.size(1) == 1) return {wi, wi.clone()};
  auto co = cos.select(1, 1).clamp(0.0, 1.0), cih = cos.select(1, 3).clamp(0.0, 1.0);
  auto so = (1.0 - co * co).clamp_min(0.0).sqrt();
  auto io = 2.0 * cih * cih - 1.0;
  // At normal incidence or exitance phi is undefined and does not matter: any value gives the same o.
  auto denom = si * so;
  auto cos_phi = torch::where(denom > 1e-12, (io - ci * co) / denom.clamp_min(1e-12), torch::ones_like(io))
                     .clamp(-1.0, 1.0);
  auto sin_phi = (1.0 - cos_phi * cos_phi).clamp_min(0.0).sqrt();
  auto wo = torch::stack({so * cos_phi, so * sin_phi, co}, 1);
  return {wi, wo};
}

std::vector<SynthMaterial> capture_materials(const Capture& c) {
  TORCH_CHECK(c.material_weights.defined() && !c.material_specs.empty(), c.source,
              ": the capture has no material ground truth to render");
  std::vector<SynthMaterial> materials;
  for (const auto& spec : c.material_specs) materials.push_back(SynthMaterial::parse(spec));
  return materials;
}

/// render_ground_truth with the capture's materials already parsed (an RGL file is read once per metrics call).
torch::Tensor render_with(const Capture& c, const std::vector<SynthMaterial>& materials,
                          const PreparedObservations& obs) {
  const int64_t K = static_cast<int64_t>(materials.size());
  TORCH_CHECK(c.material_weights.dim() == 2 && c.material_weights.size(0) == obs.n_p() &&
                  c.material_weights.size(1) == K,
              "render_ground_truth: material_weights is ", c.material_weights.sizes(), ", expected [", obs.n_p(),
              ", ", K, "]");
  TORCH_CHECK(obs.channels() == 3, "render_ground_truth: expected RGB observations, got ", obs.channels(),
              " channels");
  auto valid = obs.mask.flatten().nonzero().squeeze(1);
  auto cos = obs.cosines.reshape({-1, obs.cosines.size(2)}).index_select(0, valid).to(torch::kFloat64);
  auto point = torch::div(valid, obs.m(), "floor");
  auto [wi, wo] = directions_from_cosines(cos);
  auto f = torch::zeros({valid.numel(), 3}, torch::kFloat64);
  for (int64_t k = 0; k < K; ++k) {
    auto w = c.material_weights.select(1, k).index_select(0, point);
    auto used = (w > 1e-9).nonzero().squeeze(1);
    if (used.numel() == 0) continue;
    auto fk = materials[k].eval(wi.index_select(0, used), wo.index_select(0, used));
    f.index_add_(0, used, fk * w.index_select(0, used).unsqueeze(1));
  }
  auto radiance = obs.radiance.reshape({-1, 3}).index_select(0, valid).to(torch::kFloat64);
  auto out = torch::zeros({obs.n_p() * obs.m(), 3}, torch::kFloat64);
  out.index_copy_(0, valid, f * radiance);
  return out.view({obs.n_p(), obs.m(), 3}).to(obs.dtype());
}

}  // namespace

torch::Tensor render_ground_truth(const Capture& c, const PreparedObservations& obs) {
  return render_with(c, capture_materials(c), obs);
}

nlohmann::json ground_truth_render_metrics(const Capture& c, const CaptureSplit& s) {
  if (!c.material_weights.defined() || c.material_specs.empty()) return nullptr;
  const auto materials = capture_materials(c);
  std::vector<std::pair<double, int64_t>> per_image;  // (psnr, capture image)
  auto psnr = [&](const PreparedObservations& obs, const std::vector<int64_t>& images) {
    // The sums fit_metrics reads (train/app/metric_sums.h), so the truth's PSNR and a fit's share one formula.
    const auto sums = metric_sums(render_with(c, materials, obs), obs);
    const int64_t C = obs.channels();
    for (size_t k = 0; k < images.size(); ++k)
      if (sums.image_valid[k] > 0) per_image.emplace_back(psnr_from_mse(sums.image_mse(k, C)), images[k]);
    return psnr_from_mse(sums.mse(C));
  };
  nlohmann::json j = {{"psnr_db", psnr(s.prep_train, s.train)}, {"psnr_test_db", nullptr}};
  if (!s.test.empty()) j["psnr_test_db"] = psnr(s.prep_test, s.test);
  std::sort(per_image.begin(), per_image.end());
  nlohmann::json worst = nlohmann::json::array();
  for (size_t k = 0; k < std::min<size_t>(5, per_image.size()); ++k)
    worst.push_back({{"image", per_image[k].second}, {"psnr_db", per_image[k].first}});
  j["worst_images"] = std::move(worst);
  return j;
}

}  // namespace den
