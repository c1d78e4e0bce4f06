#include <den/data/synthetic.h>
#include <den/util/tensor_options.h>

#include <den/brdf/microfacet.h>
#include <den/data/geometry.h>
#include <den/util/checks.h>

#include <ATen/CPUGeneratorImpl.h>

#include <algorithm>
#include <cmath>
#include <sstream>

namespace den {
namespace {
// pi (3 - sqrt(5)): successive Fibonacci-spiral points turn by this angle, which never lines up with earlier
// points, so any prefix of the spiral covers the sphere (or cap) evenly.
constexpr double kGoldenAngle = 2.399963229728653;
// The golden ratio's fractional part: a low-discrepancy step for the extended materials' hues and roughnesses.
constexpr double kGoldenFraction = 0.6180339887498949;


// n points of a Fibonacci spiral over the cap z >= cos_max of the unit sphere, equal-area cells: [n, 3] float64.
// cos_max = -1 gives the whole sphere.
torch::Tensor fibonacci_cap(int64_t n, double cos_max) {
  auto k = torch::arange(n, kF64);
  auto z = 1.0 - (1.0 - cos_max) * (k + 0.5) / static_cast<double>(n);
  // 1 - z^2 >= 0 analytically; the floor removes rounding below zero at the pole.
  auto r = torch::sqrt((1.0 - z * z).clamp_min(0.0));
  auto phi = k * kGoldenAngle;
  return torch::stack({r * torch::cos(phi), r * torch::sin(phi), z}, 1);
}

std::array<double, 3> hsv_to_rgb(double h, double s, double v) {
  const double hh = 6.0 * (h - std::floor(h));
  const int sector = std::min(static_cast<int>(hh), 5);
  const double f = hh - sector, p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  switch (sector) {
    case 0: return {v, t, p};
    case 1: return {q, v, p};
    case 2: return {p, v, t};
    case 3: return {p, q, v};
    case 4: return {t, p, v};
    default: return {v, p, q};
  }
}

void check_options(const SyntheticOptions& o) {
  TORCH_CHECK(o.m() >= 1, "SyntheticOptions::m (number of images) must be >= 1, got ", o.m());
  if (o.rig() == SyntheticRig::Directional) {
    TORCH_CHECK(o.resolution() >= 4, "SyntheticOptions::resolution (normal-map size) must be >= 4, got ",
                o.resolution());
    TORCH_CHECK(o.max_light_angle() > 0.0 && o.max_light_angle() < 90.0,
                "SyntheticOptions::max_light_angle must be in (0, 90) degrees, got ", o.max_light_angle());
  } else {
    TORCH_CHECK(o.n_points() >= 1, "SyntheticOptions::n_points (surface samples) must be >= 1, got ",
                o.n_points());
    TORCH_CHECK(o.camera_distance() > 1.0 && std::isfinite(o.camera_distance()),
                "SyntheticOptions::camera_distance must be > 1 sphere radius (outside the sphere), got ",
                o.camera_distance());
  }
  TORCH_CHECK(o.n_c() >= 1, "SyntheticOptions::n_c (number of bases) must be >= 1, got ", o.n_c());
  TORCH_CHECK(o.materials().empty() || o.n_c() <= static_cast<int64_t>(o.materials().size()),
              "SyntheticOptions::n_c = ", o.n_c(), " exceeds the ", o.materials().size(),
              " materials given; give at least n_c materials, or none for the default set");
  TORCH_CHECK(o.bits() == 0 || o.bits() == 8 || o.bits() == 16, "SyntheticOptions::bits must be 0, 8 or 16, got ",
              o.bits());
  TORCH_CHECK(o.channels() == 1 || o.channels() == 3, "SyntheticOptions::channels must be 1 or 3, got ",
              o.channels());
  TORCH_CHECK(o.dtype() == torch::kFloat32 || o.dtype() == torch::kFloat64,
              "SyntheticOptions::dtype must be float32 or float64, got ", o.dtype());
  TORCH_CHECK(o.noise_sigma() >= 0.0 && std::isfinite(o.noise_sigma()),
              "SyntheticOptions::noise_sigma must be finite and >= 0, got ", o.noise_sigma());
  TORCH_CHECK(o.blend_sharpness() >= 0.0 && std::isfinite(o.blend_sharpness()),
              "SyntheticOptions::blend_sharpness must be finite and >= 0, got ", o.blend_sharpness());
  TORCH_CHECK(o.intensity() > 0.0 && std::isfinite(o.intensity()),
              "SyntheticOptions::intensity must be finite and > 0, got ", o.intensity());
  check_table_size(o.brdf().n_s(), "SyntheticOptions::brdf.n_s");
  check_table_size(o.brdf().n_t(), "SyntheticOptions::brdf.n_t");
}

void check_material(const SynthMaterial& mat, int64_t c) {
  TORCH_CHECK(mat.kind() == SynthMaterial::Kind::Analytic, "SyntheticOptions::materials[", c, "] ('", mat.spec(),
              "') is a measured material; the synthetic sphere tabulates analytic lobes only");
}

std::string describe_lobe(AnalyticLobe::Ndf ndf, double alpha, double k_s, const std::array<double, 3>& k_d,
                          double f0) {
  std::ostringstream os;
  os << (ndf == AnalyticLobe::Ndf::GGX ? "ggx" : "beckmann") << ":alpha=" << alpha << ":kd=" << k_d[0] << "/"
     << k_d[1] << "/" << k_d[2] << ":ks=" << k_s << ":f0=" << f0;
  return os.str();
}

// The geometry of one rig, in float64: everything that does not depend on the materials.
struct Geometry {
  torch::Tensor normals;      // [n_p, 3]
  torch::Tensor pixel_index;  // [n_p] int64
  torch::Tensor P;            // [n_p, m, 4] or [n_p, m, 1]
  torch::Tensor L;            // [n_p, m, 1]
  torch::Tensor M;            // [n_p, m] bool
  torch::Tensor light_dirs;   // [m, 3]
  int64_t height = 0, width = 0;
};

Geometry directional_geometry(const SyntheticOptions& o) {
  Geometry g;
  const int64_t R = o.resolution();
  g.height = g.width = R;
  // Pixel centres in [-1, 1]: x grows with the column, y shrinks with the row (row 0 at the top).
  auto coords = (torch::arange(R, kF64) + 0.5) * (2.0 / static_cast<double>(R)) - 1.0;
  auto x = coords.view({1, R}).expand({R, R}).reshape({-1});
  auto y = (-coords).view({R, 1}).expand({R, R}).reshape({-1});
  auto rho2 = x * x + y * y;
  // Strictly inside the disc, so o.n = n_z > 0 for every point kept.
  g.pixel_index = (rho2 < 1.0).nonzero().squeeze(1);
  x = x.index_select(0, g.pixel_index);
  y = y.index_select(0, g.pixel_index);
  auto nz = torch::sqrt(1.0 - rho2.index_select(0, g.pixel_index));
  g.normals = torch::stack({x, y, nz}, 1);

  g.light_dirs = fibonacci_cap(o.m(), std::cos(o.max_light_angle() * M_PI / 180.0));  // [m, 3]
  auto view = torch::tensor({0.0, 0.0, 1.0}, kF64);
  const int64_t n_p = g.normals.size(0), m = o.m();
  // Every light is within 90 degrees of the view, so i + o never vanishes and h is well defined.
  g.P = cosines_from_directions(g.normals.unsqueeze(1), g.light_dirs.unsqueeze(0), view.view({1, 1, 3}));
  auto cos_i = g.P.select(2, 0), cos_o = g.P.select(2, 1);
  g.M = (cos_i > 0.0) & (cos_o > 0.0);
  g.L = torch::full({n_p, m, 1}, o.intensity(), kF64);
  return g;
}

Geometry colocated_geometry(const SyntheticOptions& o) {
  Geometry g;
  g.normals = fibonacci_cap(o.n_points(), -1.0);  // unit sphere: position = normal
  const int64_t n_p = g.normals.size(0);
  g.pixel_index = torch::full({n_p}, -1, torch::kInt64);
  g.light_dirs = fibonacci_cap(o.m(), -1.0);
  const double d = o.camera_distance();
  auto v = (d * g.light_dirs).unsqueeze(0) - g.normals.unsqueeze(1);  // [n_p, m, 3], point to camera
  auto r2 = (v * v).sum(-1);  // >= (d - 1)^2 > 0: the cameras are outside the sphere
  auto cos_i = (v * g.normals.unsqueeze(1)).sum(-1) / torch::sqrt(r2);
  g.P = cos_i.unsqueeze(-1);
  // A convex sphere: the point sees the camera (and its flash) exactly when it faces it.
  g.M = cos_i > 0.0;
  // I0 / r^2 with I0 = intensity (d - 1)^2: `intensity` is the irradiance of the point nearest a camera.
  g.L = (o.intensity() * (d - 1.0) * (d - 1.0) / r2).unsqueeze(-1);
  return g;
}

// z [n_p, n_c] float64 from the normals [n_p, 3] (see SyntheticLayout).
torch::Tensor layout_weights(const torch::Tensor& normals, const SyntheticOptions& o) {
  const int64_t n_c = o.n_c();
  const double sector = 2.0 * M_PI / static_cast<double>(n_c);
  if (o.layout() == SyntheticLayout::Regions) {
    auto phi = torch::atan2(normals.select(1, 1), normals.select(1, 0));  // [-pi, pi]
    // phi = pi exactly would give sector n_c: fold it into the last sector.
    auto index = ((phi + M_PI) / sector).floor().clamp(0.0, static_cast<double>(n_c - 1)).to(torch::kInt64);
    return torch::one_hot(index, n_c).to(torch::kFloat64);
  }
  auto centre = -M_PI + (torch::arange(n_c, kF64) + 0.5) * sector;                    // [n_c]
  auto d = torch::stack({torch::cos(centre), torch::sin(centre), torch::zeros_like(centre)}, 1);  // [n_c, 3]
  return torch::softmax(o.blend_sharpness() * normals.mm(d.t()), 1);
}
}  // namespace

SynthMaterial synthetic_material(AnalyticLobe::Ndf ndf, double alpha, double k_s, const std::array<double, 3>& k_d,
                                 double f0) {
  AnalyticLobe lobe;
  lobe.ndf = ndf;
  lobe.alpha = alpha;
  lobe.k_d = k_d;
  lobe.k_s = {{k_s, k_s, k_s}};
  lobe.f0 = f0;
  return SynthMaterial::analytic(lobe, ndf == AnalyticLobe::Ndf::GGX ? "ggx" : "beckmann",
                                 describe_lobe(ndf, alpha, k_s, k_d, f0));
}

std::vector<SynthMaterial> default_synthetic_materials(int64_t n_c, double f0) {
  TORCH_CHECK(n_c >= 1, "default_synthetic_materials: n_c must be >= 1, got ", n_c);
  using Ndf = AnalyticLobe::Ndf;
  // k_s is large next to a normalised lobe's 1 because F0 = 0.04 scales the specular term near normal
  // incidence: F0 k_s is the specular albedo. These put the shiny highlight near 0.9 under unit irradiance.
  std::vector<SynthMaterial> mats = {
      synthetic_material(Ndf::Beckmann, 0.15, 5.0, {{0.40, 0.06, 0.05}}, f0),  // shiny, dark red
      synthetic_material(Ndf::GGX, 0.30, 10.0, {{0.12, 0.50, 0.14}}, f0),      // medium, green
      synthetic_material(Ndf::Beckmann, 0.50, 12.0, {{0.50, 0.58, 0.80}}, f0), // rough, blue-white
  };
  for (int64_t c = static_cast<int64_t>(mats.size()); c < n_c; ++c) {
    const double t = static_cast<double>(c) * kGoldenFraction;
    const double alpha = 0.1 + 0.5 * (t - std::floor(t));
    // Peak specular pixel F0 k_s D(0) / 4 ~ 0.35 needs k_s ~ 110 alpha^2; capped so rough lobes stay dim.
    mats.push_back(synthetic_material((c % 2 == 1) ? Ndf::GGX : Ndf::Beckmann, alpha,
                                      std::min(110.0 * alpha * alpha, 12.0), hsv_to_rgb(t + 0.1, 0.6, 0.6), f0));
  }
  mats.resize(static_cast<size_t>(n_c));
  return mats;
}

torch::Tensor tabulate_material(const SynthMaterial& material, int64_t n_s) {
  check_material(material, 0);
  auto lobe = tabulate_ndf(n_s, [&](const torch::Tensor& theta) { return material.ndf(theta); });
  const auto& k_s = material.lobe().k_s;
  return torch::stack({k_s[0] * lobe, k_s[1] * lobe, k_s[2] * lobe}, 1);
}

namespace {

// B_true [n_s + 1, n_c, C] float64 of the materials; fold_f0: the co-located rig's Fresnel, F0 times the table.
torch::Tensor true_tables(const std::vector<SynthMaterial>& materials, int64_t n_s, int64_t C, bool fold_f0) {
  const auto n_c = static_cast<int64_t>(materials.size());
  auto B = torch::zeros({n_s + 1, n_c, C}, kF64);
  for (int64_t c = 0; c < n_c; ++c) {
    const auto& mat = materials[static_cast<size_t>(c)];
    check_material(mat, c);
    const auto& l = mat.lobe();
    const double fold = fold_f0 ? l.f0 : 1.0;
    auto table = tabulate_material(mat, n_s);  // [n_s, 3]
    const bool grey_ks = l.k_s[0] == l.k_s[1] && l.k_s[1] == l.k_s[2];
    auto spec = C == 3 ? table : (grey_ks ? table.narrow(1, 0, 1) : table.mean(1, true));
    B.narrow(0, 0, n_s).select(1, c).copy_(fold * spec);
    if (C == 3) {
      B[n_s][c].copy_(torch::tensor({l.k_d[0], l.k_d[1], l.k_d[2]}, kF64));
    } else {
      B[n_s][c].fill_((l.k_d[0] + l.k_d[1] + l.k_d[2]) / 3.0);
    }
  }
  return B;
}

// Pixel noise (masked observations kept at 0) and quantisation, as SyntheticOptions asks.
torch::Tensor sensor_pixels(torch::Tensor I, const torch::Tensor& mask, const SyntheticOptions& options) {
  if (options.noise_sigma() > 0.0) {
    auto gen = at::detail::createCPUGenerator(options.seed());
    I = I + options.noise_sigma() * torch::randn(I.sizes(), gen, torch::TensorOptions().dtype(options.dtype()));
    I = torch::where(mask, I, torch::zeros_like(I));
  }
  if (options.bits() > 0) {
    const double levels = static_cast<double>((int64_t{1} << options.bits()) - 1);
    // What a PNG stores: clipped to the sensor's range, rounded to the nearest code.
    I = (I.clamp(0.0, 1.0) * levels).round() / levels;
  }
  return I.contiguous();
}

}  // namespace

Capture make_synthetic_capture(const SyntheticOptions& options) {
  check_options(options);
  torch::NoGradGuard no_grad;
  const bool colocated = options.rig() == SyntheticRig::Colocated;
  const auto dtype = options.dtype();
  const int64_t n_c = options.n_c(), C = options.channels();

  Capture cap;
  cap.brdf = options.brdf();
  cap.brdf.colocated(colocated);
  // Co-located: i.h = 1 so F = F0 everywhere; the model has no Fresnel there and F0 goes into the table.
  const bool fold_f0 = colocated && cap.brdf.fresnel();
  if (colocated) cap.brdf.fresnel(false);
  cap.materials = options.materials().empty() ? default_synthetic_materials(n_c) : options.materials();
  cap.materials.resize(static_cast<size_t>(n_c));
  std::vector<double> f0;
  for (const auto& mat : cap.materials) f0.push_back(mat.lobe().f0);
  const auto true_f0 = torch::tensor(f0, torch::TensorOptions().dtype(dtype));
  cap.f0 = true_f0[0].item<double>();

  Geometry g = colocated ? colocated_geometry(options) : directional_geometry(options);
  const int64_t n_p = g.normals.size(0), m = options.m();
  cap.height = g.height;
  cap.width = g.width;
  cap.bit_depth = static_cast<int>(options.bits());
  cap.pixel_index = g.pixel_index;
  cap.normals = g.normals.to(dtype);
  cap.light_dirs = g.light_dirs.to(dtype);
  cap.z_true = layout_weights(g.normals, options).to(dtype).contiguous();
  cap.B_true = true_tables(cap.materials, cap.brdf.n_s(), C, fold_f0).to(dtype);

  auto& obs = cap.obs;
  obs.P = g.P.to(dtype).contiguous();
  obs.L = g.L.expand({n_p, m, C}).to(dtype).contiguous();
  obs.M = g.M.contiguous();

  // The reference model, in the output dtype and from the output P, so re-rendering reproduces I exactly.
  // radiance is built as den::prepare builds it: L (i.n) M, with i.n clamped to [0, 1] as the model clamps
  // every cosine (masked observations have i.n <= 0, and M zeroes them anyway).
  auto terms = make_observation_terms(obs.P, cap.brdf);
  auto rho_c = eval_bases(TabulatedSvbrdf(cap.B_true, true_f0, cap.brdf, "synthetic B_true"), terms);
  auto mask = obs.M.unsqueeze(-1);
  auto radiance = obs.L * obs.P.select(2, 0).clamp(0.0, 1.0).unsqueeze(-1) * mask.to(dtype);
  obs.I = sensor_pixels(render(cap.z_true, rho_c, radiance), mask, options);
  validate(obs, "synthetic capture");
  return cap;
}

}  // namespace den
