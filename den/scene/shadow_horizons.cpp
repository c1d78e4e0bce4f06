#include <den/scene/shadow_horizons.h>

#include <cmath>

namespace den {
namespace {

/// Sector [m] int64 and elevation [m] float64 of each light of `light_dirs` [m, 3].
std::pair<torch::Tensor, torch::Tensor> sector_and_elevation(const torch::Tensor& light_dirs, int64_t sectors,
                                                             const char* who) {
  TORCH_CHECK(light_dirs.dim() == 2 && light_dirs.size(1) == 3, who, ": light_dirs has shape ", light_dirs.sizes(),
              "; expected [m, 3]");
  const auto l = light_dirs.to(torch::kFloat64);
  const auto azimuth = torch::atan2(l.select(1, 1), l.select(1, 0));  // in [-pi, pi]
  const auto sector = ((azimuth + M_PI) / (2 * M_PI) * sectors).floor().to(torch::kInt64).clamp(0, sectors - 1);
  // (clamped: a unit vector's z may round past 1)
  const auto elevation = torch::asin(l.select(1, 2).clamp(-1.0, 1.0));
  return {sector, elevation};
}

}  // namespace

int64_t ShadowHorizons::points_changed() const {
  return set.defined() ? set.any(1).sum().item<int64_t>() : 0;
}

torch::Tensor ShadowHorizons::visibility(const torch::Tensor& light_dirs, const torch::Tensor& geometric) const {
  TORCH_CHECK(elevation.defined() && elevation.dim() == 2 && set.defined() && set.sizes() == elevation.sizes(),
              "ShadowHorizons::visibility: no horizons");
  const auto [sector, light_elevation] = sector_and_elevation(light_dirs, sectors(), "ShadowHorizons::visibility");
  TORCH_CHECK(geometric.dim() == 2 && geometric.size(0) == elevation.size(0) && geometric.size(1) == light_dirs.size(0),
              "ShadowHorizons::visibility: geometric V has shape ", geometric.sizes(), "; expected [n_p, m] = [",
              elevation.size(0), ", ", light_dirs.size(0), "]");
  const auto h = elevation.index_select(1, sector);  // [n_p, m]
  const auto lit = (light_elevation.unsqueeze(0) > h).to(geometric.scalar_type());
  return torch::where(set.index_select(1, sector), lit, geometric).contiguous();
}

ShadowHorizons fit_shadow_horizons(const torch::Tensor& photo, const torch::Tensor& lit_render,
                                   const torch::Tensor& mask, const torch::Tensor& geometric,
                                   const torch::Tensor& light_dirs, const ShadowHorizonOptions& options) {
  const char* who = "fit_shadow_horizons";
  TORCH_CHECK(options.sectors() >= 1, who, ": sectors must be >= 1, got ", options.sectors());
  TORCH_CHECK(options.min_gain() >= 0 && options.min_gain() < 1, who, ": min_gain must be in [0, 1), got ",
              options.min_gain());
  TORCH_CHECK(photo.dim() == 3, who, ": photo has shape ", photo.sizes(), "; expected [n_p, m, C]");
  TORCH_CHECK(lit_render.sizes() == photo.sizes(), who, ": lit_render has shape ", lit_render.sizes(),
              "; expected photo's ", photo.sizes());
  const int64_t n_p = photo.size(0), m = photo.size(1);
  TORCH_CHECK(mask.dim() == 2 && mask.size(0) == n_p && mask.size(1) == m && mask.scalar_type() == torch::kBool,
              who, ": mask has shape ", mask.sizes(), " and dtype ", mask.scalar_type(), "; expected [n_p, m] = [", n_p,
              ", ", m, "] bool");
  TORCH_CHECK(geometric.dim() == 2 && geometric.size(0) == n_p && geometric.size(1) == m, who,
              ": geometric V has shape ", geometric.sizes(), "; expected [n_p, m] = [", n_p, ", ", m, "]");
  TORCH_CHECK(light_dirs.dim() == 2 && light_dirs.size(0) == m, who, ": light_dirs has shape ", light_dirs.sizes(),
              "; expected [m, 3] = [", m, ", 3]");
  const auto [sector, light_elevation] = sector_and_elevation(light_dirs, options.sectors(), who);
  const auto I = photo.to(torch::kFloat64), R = lit_render.to(torch::kFloat64);
  const auto Mf = mask.to(torch::kFloat64).unsqueeze(-1);
  const auto Vg = geometric.to(torch::kFloat64).unsqueeze(-1);
  // Per observation: the squared error if the light is blocked, if it reaches the point, and under the height
  // field's V.
  const auto if_dark = (I.pow(2) * Mf).sum(-1);           // [n_p, m]
  const auto if_lit = ((I - R).pow(2) * Mf).sum(-1);
  const auto if_geometric = ((I - Vg * R).pow(2) * Mf).sum(-1);
  ShadowHorizons h;
  h.elevation = torch::zeros({n_p, options.sectors()}, torch::kFloat64);
  h.set = torch::zeros({n_p, options.sectors()}, torch::kBool);
  for (int64_t s = 0; s < options.sectors(); ++s) {
    const auto in_sector = (sector == s).nonzero().flatten();
    const int64_t k_lights = in_sector.numel();
    if (k_lights == 0) continue;
    const auto [e, order] = light_elevation.index_select(0, in_sector).sort();
    const auto js = in_sector.index_select(0, order);
    auto zeros = torch::zeros({n_p, 1}, torch::kFloat64);
    // Threshold k (k = 0..K) blocks the k lowest lights: error = sum of if_dark below + sum of if_lit above.
    const auto dark_below = torch::cat({zeros, if_dark.index_select(1, js).cumsum(1)}, 1);  // [n_p, K + 1]
    const auto lit_below = torch::cat({zeros, if_lit.index_select(1, js).cumsum(1)}, 1);
    const auto error = dark_below + (lit_below.narrow(1, k_lights, 1) - lit_below);
    const auto [best, k] = error.min(1);
    const auto base = if_geometric.index_select(1, js).sum(1);
    const auto adopt = best < (1.0 - options.min_gain()) * base;
    // The threshold between the k-th and (k+1)-th lowest lights; below all (k = 0) or above all (k = K): +-pi,
    // past any elevation.
    const auto pi = torch::full({1}, M_PI, torch::kFloat64);
    const auto between = torch::cat({-pi, 0.5 * (e.narrow(0, 0, k_lights - 1) + e.narrow(0, 1, k_lights - 1)), pi});
    h.elevation.select(1, s).copy_(torch::where(adopt, between.index_select(0, k), torch::zeros_like(best)));
    h.set.select(1, s).copy_(adopt);
  }
  return h;
}

}  // namespace den
