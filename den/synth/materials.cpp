#include <den/synth/materials.h>

#include <den/brdf/fresnel.h>
#include <den/brdf/ndf_table.h>

#include <cmath>
#include <cstdlib>
#include <sstream>

namespace den {
namespace {

struct Preset {
  const char* name;
  AnalyticLobe lobe;
};

// The documented presets (materials.h): distinct albedos and roughnesses, so that a fit can tell them apart.
const std::vector<Preset>& presets() {
  static const std::vector<Preset> table = {
      {"red-plastic", {0.20, {{0.60, 0.08, 0.06}}, {{1.0, 1.0, 1.0}}, 0.04}},
      {"blue-rubber", {0.55, {{0.06, 0.12, 0.45}}, {{1.0, 1.0, 1.0}}, 0.04}},
      {"gold-metal", {0.25, {{0.02, 0.015, 0.005}}, {{1.0, 0.78, 0.34}}, 0.9}},
      {"white-matte", {0.80, {{0.80, 0.80, 0.78}}, {{0.3, 0.3, 0.3}}, 0.04}},
      {"green-glossy", {0.10, {{0.08, 0.40, 0.10}}, {{1.0, 1.0, 1.0}}, 0.04}},
      {"grey-satin", {0.35, {{0.30, 0.30, 0.30}}, {{0.8, 0.8, 0.8}}, 0.04}},
  };
  return table;
}

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> parts;
  std::stringstream in(s);
  std::string part;
  while (std::getline(in, part, sep)) parts.push_back(part);
  if (!s.empty() && s.back() == sep) parts.emplace_back();
  return parts;
}

double parse_number(const std::string& text, const std::string& spec, const std::string& key) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  TORCH_CHECK(!text.empty() && end == text.c_str() + text.size() && std::isfinite(v), "material '", spec,
              "': ", key, " expected a finite number, got '", text, "'");
  return v;
}

// One value (grey) or three separated by '/'.
std::array<double, 3> parse_rgb(const std::string& text, const std::string& spec, const std::string& key) {
  const auto parts = split(text, '/');
  TORCH_CHECK(parts.size() == 1 || parts.size() == 3, "material '", spec, "': ", key,
              " expected one number or three as R/G/B, got '", text, "'");
  std::array<double, 3> rgb{};
  for (size_t c = 0; c < 3; ++c) rgb[c] = parse_number(parts[parts.size() == 1 ? 0 : c], spec, key);
  return rgb;
}

void check_lobe(const AnalyticLobe& lobe, const std::string& spec) {
  // alpha below 0.01 makes D's peak (1 / (pi alpha^2) > 3000) narrower than a pixel's footprint: a renderer
  // without importance sampling would alias it; above 1 GGX is no longer a microfacet roughness.
  TORCH_CHECK(lobe.alpha >= 0.01 && lobe.alpha <= 1.0, "material '", spec, "': alpha expected in [0.01, 1], got ",
              lobe.alpha);
  for (int c = 0; c < 3; ++c) {
    TORCH_CHECK(lobe.k_d[c] >= 0.0 && lobe.k_d[c] <= 1.0, "material '", spec, "': kd expected in [0, 1], got ",
                lobe.k_d[c]);
    TORCH_CHECK(lobe.k_s[c] >= 0.0, "material '", spec, "': ks expected >= 0, got ", lobe.k_s[c]);
  }
  TORCH_CHECK(lobe.f0 >= 0.0 && lobe.f0 <= 1.0, "material '", spec, "': f0 expected in [0, 1], got ", lobe.f0);
}

AnalyticLobe parse_ggx(const std::string& spec) {
  AnalyticLobe lobe;
  const auto fields = split(spec, ':');
  for (size_t f = 1; f < fields.size(); ++f) {
    const auto eq = fields[f].find('=');
    TORCH_CHECK(eq != std::string::npos, "material '", spec, "': expected key=value after 'ggx:', got '",
                fields[f], "' (keys: alpha, kd, ks, f0)");
    const std::string key = fields[f].substr(0, eq), value = fields[f].substr(eq + 1);
    if (key == "alpha") {
      lobe.alpha = parse_number(value, spec, key);
    } else if (key == "kd") {
      lobe.k_d = parse_rgb(value, spec, key);
    } else if (key == "ks") {
      lobe.k_s = parse_rgb(value, spec, key);
    } else if (key == "f0") {
      lobe.f0 = parse_number(value, spec, key);
    } else {
      TORCH_CHECK(false, "material '", spec, "': unknown key '", key, "' (expected alpha, kd, ks or f0)");
    }
  }
  return lobe;
}

torch::Tensor rgb_tensor(const std::array<double, 3>& v) {
  return torch::tensor({v[0], v[1], v[2]}, torch::kFloat64);
}

}  // namespace

std::vector<std::string> synth_preset_names() {
  std::vector<std::string> names;
  for (const auto& p : presets()) names.emplace_back(p.name);
  return names;
}

SynthMaterial SynthMaterial::analytic(const AnalyticLobe& lobe, const std::string& name, const std::string& spec) {
  check_lobe(lobe, spec);
  SynthMaterial m;
  m.kind_ = Kind::Analytic;
  m.name_ = name;
  m.spec_ = spec;
  m.lobe_ = lobe;
  return m;
}

SynthMaterial SynthMaterial::parse(const std::string& spec) {
  if (ends_with(spec, ".bsdf")) {
    SynthMaterial m;
    m.kind_ = Kind::Rgl;
    m.spec_ = spec;
    try {
      m.rgl_ = std::make_shared<const RglMaterial>(RglMaterial::load(spec));
    } catch (const c10::Error& e) {
      TORCH_CHECK(false, "material '", spec, "': expected a readable RGL .bsdf file: ", e.what_without_backtrace());
    }
    m.name_ = m.rgl_->name();
    return m;
  }
  if (spec == "ggx" || spec.rfind("ggx:", 0) == 0) return analytic(parse_ggx(spec), "ggx", spec);
  for (const auto& p : presets())
    if (spec == p.name) return analytic(p.lobe, p.name, spec);
  std::string names;
  for (const auto& n : synth_preset_names()) names += (names.empty() ? "" : ", ") + n;
  TORCH_CHECK(false, "material '", spec, "': expected a path ending in .bsdf, a preset (", names,
              ") or ggx:alpha=A:kd=R/G/B:ks=S:f0=F");
}

const RglMaterial& SynthMaterial::rgl() const {
  TORCH_CHECK(kind_ == Kind::Rgl && rgl_, "SynthMaterial '", spec_, "' is not an RGL material");
  return *rgl_;
}

torch::Tensor ggx_specular(const torch::Tensor& wi, const torch::Tensor& wo, double alpha, double f0) {
  auto ci = wi.select(1, 2), co = wo.select(1, 2);
  auto h = wi + wo;
  // |i + o| = 0 only for i = -o, which cannot have both above the horizon (masked below); the floor keeps the
  // division finite there.
  h = h / h.norm(2, 1, true).clamp_min(1e-12);
  auto cos_h = h.select(1, 2).clamp(0.0, 1.0);
  auto i_h = (wi * h).sum(1).clamp(0.0, 1.0);
  const double a2 = alpha * alpha;
  auto d = a2 / (M_PI * (cos_h * cos_h * (a2 - 1.0) + 1.0).pow(2));
  auto fresnel = schlick_fresnel(f0, schlick_weight(i_h));
  auto cip = ci.clamp_min(0.0), cop = co.clamp_min(0.0);
  auto denom = cop * torch::sqrt(cip * cip * (1.0 - a2) + a2) + cip * torch::sqrt(cop * cop * (1.0 - a2) + a2);
  // denom > 0 wherever both cosines are > 0 (alpha >= 0.01 keeps each square root >= alpha); the floor only
  // guards the masked-out entries.
  auto spec = 0.5 * d * fresnel / denom.clamp_min(1e-300);
  return torch::where((ci > 0) & (co > 0), spec, torch::zeros_like(spec));
}

torch::Tensor SynthMaterial::eval(const torch::Tensor& wi, const torch::Tensor& wo) const {
  TORCH_CHECK(wi.dim() == 2 && wi.size(1) == 3 && wo.sizes() == wi.sizes(), "SynthMaterial::eval: wi and wo ",
              "expected [k, 3], got ", wi.sizes(), " and ", wo.sizes());
  TORCH_CHECK(kind_ == Kind::Rgl || lobe_.ndf == AnalyticLobe::Ndf::GGX, "SynthMaterial::eval: material '", spec_,
              "' has a Beckmann lobe; only GGX lobes (and RGL materials) are rendered");
  auto i = wi.to(torch::kFloat64).contiguous(), o = wo.to(torch::kFloat64).contiguous();
  // Measured: the camera direction o is the one RglMaterial (like Mitsuba's si.wi) conditions on, and the light
  // direction i the sampled one whose cosine its value carries. That is how Mitsuba renders these files, and it
  // keeps f_r (i.n) = the stored, bounded value: the other order divides by the camera's cosine, which the
  // measured data does not cancel at grazing views (f_r up to ~1e4 / sr at silhouettes).
  if (kind_ == Kind::Rgl) return rgl_->eval(o, i);
  auto above = ((i.select(1, 2) > 0) & (o.select(1, 2) > 0)).to(torch::kFloat64).unsqueeze(1);
  auto diffuse = rgb_tensor(lobe_.k_d).unsqueeze(0) / M_PI * above;
  auto spec = ggx_specular(i, o, lobe_.alpha, lobe_.f0).unsqueeze(1) * rgb_tensor(lobe_.k_s).unsqueeze(0);
  return diffuse + spec;
}

torch::Tensor SynthMaterial::ndf(const torch::Tensor& theta_h) const {
  auto t = theta_h.to(torch::kFloat64);
  if (kind_ == Kind::Rgl) return rgl_->ndf(t);
  return lobe_.ndf == AnalyticLobe::Ndf::GGX ? ggx_ndf(t, lobe_.alpha) : beckmann_ndf(t, lobe_.alpha);
}

}  // namespace den
