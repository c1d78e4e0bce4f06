// The GGX summary of a tabulated NDF: weighted least squares over the amplitude (closed form) and log alpha
// (dense grid, then golden section), and the metallic / base-colour rule of the glTF material.
#include <den/export/ggx_fit.h>

#include <den/brdf/ndf_table.h>
#include <den/util/checks.h>

#include <algorithm>
#include <cmath>

namespace den {
namespace {

// What fit_ggx needs of the table, once.
struct FitProblem {
  int64_t n_s = 0;
  torch::Tensor D;  // [n_s] float64
  torch::Tensor q;  // [n_s] float64 quadrature weights of k_s
  double dd = 0.0;  // sum q D^2
};

// Relative error and amplitude of the best a * G(alpha) for each alpha [n] (float64): {error [n], a [n]}.
std::pair<torch::Tensor, torch::Tensor> errors_at(const FitProblem& p, const torch::Tensor& alpha) {
  auto G = ggx_tables(p.n_s, alpha);                 // [n, n_s]
  auto gd = (G * (p.q * p.D).unsqueeze(0)).sum(1);   // sum q G D
  auto gg = (G * G * p.q.unsqueeze(0)).sum(1);       // sum q G^2
  auto a = gd / gg.clamp_min(1e-300);
  // sum q (D - a G)^2 = dd - 2 a gd + a^2 gg = dd - gd^2 / gg at the optimum a.
  auto residual = (p.dd - a * gd).clamp_min(0.0);
  return {torch::sqrt(residual / p.dd), a};
}

double error_at(const FitProblem& p, double log_alpha) {
  auto alpha = torch::full({1}, std::exp(log_alpha), torch::kFloat64);
  return errors_at(p, alpha).first.item<double>();
}

torch::Tensor as_vector3(const torch::Tensor& t, const char* name) {
  TORCH_CHECK(t.defined() && t.dim() == 1 && (t.size(0) == 1 || t.size(0) == 3), name, " has shape ",
              shape_string(t), "; expected [C] with C = 1 or 3");
  check_finite(t, name);
  return t.to(torch::kFloat32).expand({3}).contiguous();
}

}  // namespace

torch::Tensor ggx_tables(int64_t n_s, const torch::Tensor& alpha) {
  check_table_size(n_s, "n_s");
  TORCH_CHECK(alpha.dim() == 1 && alpha.scalar_type() == torch::kFloat64,
              "ggx_tables: alpha must be [n_alpha] float64, got ", shape_string(alpha), " ", alpha.scalar_type());
  TORCH_CHECK((alpha > 0).all().item<bool>(), "ggx_tables: alpha must be > 0");
  auto theta = ndf_sample_angles(n_s).unsqueeze(0);  // [1, n_s]
  auto a2 = (alpha * alpha).unsqueeze(1);             // [n, 1]
  // alpha^2 / (pi (alpha^2 cos^2 + sin^2)^2), the form of ggx_ndf that stays finite at pi/2.
  return a2 / (M_PI * (a2 * torch::cos(theta).pow(2) + torch::sin(theta).pow(2)).pow(2));
}

GgxFit fit_ggx(const torch::Tensor& ndf_table, const GgxFitOptions& options) {
  TORCH_CHECK(ndf_table.defined() && ndf_table.dim() == 1, "fit_ggx: ndf_table has shape ",
              shape_string(ndf_table), "; expected [n_s]");
  check_table_size(ndf_table.size(0), "fit_ggx: ndf_table's n_s");
  check_finite(ndf_table, "fit_ggx: ndf_table");
  TORCH_CHECK((ndf_table >= 0).all().item<bool>(), "fit_ggx: ndf_table holds negative samples; expected D >= 0");
  TORCH_CHECK(options.alpha_min() > 0 && options.alpha_max() > options.alpha_min(),
              "fit_ggx: expected 0 < alpha_min < alpha_max, got ", options.alpha_min(), ", ", options.alpha_max());
  TORCH_CHECK(options.grid() >= 3, "fit_ggx: grid must be >= 3, got ", options.grid());

  FitProblem p;
  p.n_s = ndf_table.size(0);
  p.D = ndf_table.to(torch::kFloat64).contiguous();
  p.q = specular_weights(p.n_s);
  p.dd = (p.q * p.D * p.D).sum().item<double>();
  GgxFit fit;
  fit.scale = (p.q * p.D).sum().item<double>();
  if (!(p.dd > 0.0)) {  // an all-zero table: no lobe to fit
    fit.alpha = options.alpha_max();
    fit.roughness = std::sqrt(fit.alpha);
    return fit;
  }

  const double lo = std::log(options.alpha_min()), hi = std::log(options.alpha_max());
  auto log_grid = torch::linspace(lo, hi, options.grid(), torch::kFloat64);
  auto err = errors_at(p, torch::exp(log_grid)).first;
  const int64_t best = err.argmin().item<int64_t>();
  const double step = (hi - lo) / static_cast<double>(options.grid() - 1);
  // Golden section on the bracket around the best grid point (clipped to the range).
  double a = std::max(lo, lo + step * static_cast<double>(best - 1));
  double b = std::min(hi, lo + step * static_cast<double>(best + 1));
  const double inv_phi = (std::sqrt(5.0) - 1.0) / 2.0;
  double c = b - inv_phi * (b - a), d = a + inv_phi * (b - a);
  double fc = error_at(p, c), fd = error_at(p, d);
  while (b - a > options.tolerance()) {
    if (fc < fd) {
      b = d, d = c, fd = fc;
      c = b - inv_phi * (b - a), fc = error_at(p, c);
    } else {
      a = c, c = d, fc = fd;
      d = a + inv_phi * (b - a), fd = error_at(p, d);
    }
  }
  double log_alpha = 0.5 * (a + b);
  // The grid point itself may beat the refined one at a bound of the range.
  if (err[best].item<double>() < error_at(p, log_alpha)) log_alpha = log_grid[best].item<double>();
  auto alpha = torch::full({1}, std::exp(log_alpha), torch::kFloat64);
  auto [e, amp] = errors_at(p, alpha);
  fit.alpha = alpha.item<double>();
  fit.roughness = std::sqrt(fit.alpha);
  fit.amplitude = amp.item<double>();
  fit.relative_error = e.item<double>();
  return fit;
}

double derive_metallic(const torch::Tensor& kd, const torch::Tensor& specular) {
  const double d = as_vector3(kd, "derive_metallic: kd").mean().item<double>();
  const double s = as_vector3(specular, "derive_metallic: specular").mean().item<double>();
  const double excess = s - kDielectricF0;
  if (excess <= 0.0) return 0.0;
  return std::clamp(excess / (excess + std::max(d, 0.0)), 0.0, 1.0);
}

torch::Tensor derive_base_color(const torch::Tensor& kd, const torch::Tensor& specular, double metallic) {
  TORCH_CHECK(std::isfinite(metallic) && metallic >= 0.0 && metallic <= 1.0,
              "derive_base_color: metallic must be in [0, 1], got ", metallic);
  auto k = as_vector3(kd, "derive_base_color: kd");
  auto s = as_vector3(specular, "derive_base_color: specular");
  return ((1.0 - metallic) * k + metallic * s).clamp(0.0, 1.0);
}

std::vector<BasisMaterial> basis_materials(const torch::Tensor& B, const torch::Tensor& f0,
                                           const GgxFitOptions& options) {
  TORCH_CHECK(B.defined() && B.dim() == 3 && B.size(0) >= 3 && (B.size(2) == 1 || B.size(2) == 3),
              "basis_materials: B has shape ", shape_string(B), "; expected [n_s + 1, n_c, C] with C = 1 or 3");
  check_finite(B, "basis_materials: B");
  const int64_t n_s = B.size(0) - 1, n_c = B.size(1);
  TORCH_CHECK(f0.defined() && f0.dim() <= 1 && (f0.numel() == 1 || f0.numel() == n_c), "basis_materials: f0 has shape ",
              shape_string(f0), "; expected [n_c] = [", n_c, "] or one value");
  check_finite(f0, "basis_materials: f0");
  auto F0 = f0.to(torch::kFloat64).reshape({-1}).expand({n_c});
  auto Bd = B.to(torch::kFloat64);
  auto q = specular_weights(n_s);
  std::vector<BasisMaterial> out;
  for (int64_t c = 0; c < n_c; ++c) {
    auto ndf = Bd.narrow(0, 0, n_s).select(1, c);  // [n_s, C]
    BasisMaterial m;
    m.fit = fit_ggx(ndf.mean(1), options);
    m.kd = Bd.select(0, n_s).select(0, c).to(torch::kFloat32).expand({3}).contiguous();
    auto ks = (q.unsqueeze(1) * ndf).sum(0);  // [C]
    m.specular = (ks * F0[c]).to(torch::kFloat32).expand({3}).contiguous();
    m.metallic = derive_metallic(m.kd, m.specular);
    m.base_color = derive_base_color(m.kd, m.specular, m.metallic);
    out.push_back(std::move(m));
  }
  return out;
}

MaterialTextures material_textures(const std::vector<BasisMaterial>& bases, const torch::Tensor& weights) {
  const auto n_c = static_cast<int64_t>(bases.size());
  TORCH_CHECK(n_c > 0, "material_textures: no bases");
  TORCH_CHECK(weights.defined() && weights.dim() == 3 && weights.size(2) == n_c, "material_textures: weights has shape ",
              shape_string(weights), "; expected [H, W, n_c] with n_c = ", n_c);
  check_finite(weights, "material_textures: weights");
  TORCH_CHECK((weights >= 0).all().item<bool>(), "material_textures: weights holds negative values; expected >= 0");
  std::vector<torch::Tensor> colors, mr;
  for (const auto& b : bases) {
    colors.push_back(b.base_color.to(torch::kFloat32));
    mr.push_back(torch::tensor({0.0f, static_cast<float>(b.fit.roughness), static_cast<float>(b.metallic)}));
  }
  auto C = torch::stack(colors);  // [n_c, 3]
  auto R = torch::stack(mr);      // [n_c, 3]
  auto z = weights.to(torch::kFloat32);
  // Texels without weight get the mean basis.
  auto sum = z.sum(2, true);
  z = z + (sum <= 0).to(torch::kFloat32) / static_cast<double>(n_c);
  sum = z.sum(2, true);
  MaterialTextures t;
  // The colour scales with the weights (free-scale weights carry a texel's brightness); roughness and
  // metallic are averages, over the weights normalised to sum 1. Clamped to glTF's [0, 1].
  t.base_color = torch::matmul(z, C).clamp(0.0, 1.0).contiguous();
  t.metallic_roughness = torch::matmul(z / sum, R).clamp(0.0, 1.0).contiguous();
  return t;
}

}  // namespace den
