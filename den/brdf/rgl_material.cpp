// Measured RGL BRDFs evaluated as Mitsuba 3's `measured` plugin does (src/bsdfs/measured.cpp, eval()):
//   m = normalize(i + o); u_i = (sqrt(theta_i / (pi/2)), (phi_i + pi) / 2pi);
//   u_m = (sqrt(theta_m / (pi/2)), frac((phi_m - phi_i + pi) / 2pi))        (isotropic: phi relative to i)
//   s = VNDF^-1(u_m | phi_i, theta_i)                 (the continuous marginal warp, inverted; den/brdf/rgl_warp.h)
//   value = rgb(s | phi_i, theta_i, channel) * D(u_m) / (4 sigma(u_i))      (when the file's jacobian flag is set)
// Mitsuba's BSDF::eval returns f_r * cos(theta_o): the stored rgb is the sample weight f_r cos(theta_o) / pdf of
// the VNDF sampling, whose pdf is D / (4 sigma). So f_r = value / cos(theta_o), which eval() returns.
#include <den/brdf/rgl_material.h>
#include <den/util/tensor_options.h>

#include <den/brdf/rgl_warp.h>
#include <den/io/tensor_file.h>
#include <den/util/checks.h>

#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <vector>

namespace den {

struct RglMaterial::Data {
  RglMarginal2D vndf;   // [phi_i, theta_i] -> density over u_m, with its CDFs
  RglMarginal2D rgb;    // [phi_i, theta_i] x 3 channels over the warped sample
  RglMarginal2D ndf;    // [n_phi, n_theta] over (u_theta, u_phi), no parameters
  RglMarginal2D sigma;  // likewise
  bool jacobian = true;

  // Mitsuba's eval() for one pair (isotropic): f_r cos(theta_o) per channel into out[3]. Both directions must
  // be above the horizon.
  void eval(const double* wi, const double* wo, double* out) const;
};

namespace {

constexpr double kPi = M_PI;

double theta2u(double theta) { return std::sqrt(theta * (2.0 / kPi)); }
double phi2u(double phi) { return (phi + kPi) * (0.5 / kPi); }

// Mitsuba's elevation(): the polar angle of a unit vector, stable near the pole (acos is not). safe_asin:
// rounding can push half the chord length just past 1 at the antipode.
double elevation(double x, double y, double z) {
  const double dist = std::sqrt(x * x + y * y + (z - 1) * (z - 1));
  return 2.0 * std::asin(std::min(1.0, 0.5 * dist));
}


// A field of the file: present, of the expected kind, rank and sizes (-1: free), and finite when floating.
class FieldChecker {
 public:
  FieldChecker(const std::string& path, const std::map<std::string, torch::Tensor>& fields)
      : path_(path), fields_(fields) {}

  const torch::Tensor& get(const std::string& name, bool floating, const std::vector<int64_t>& shape,
                           const std::string& layout) const {
    auto it = fields_.find(name);
    TORCH_CHECK(it != fields_.end(), "RglMaterial::load: ", path_, ": field '", name, "' is missing");
    const auto& t = it->second;
    const auto want = floating ? torch::kFloat64 : torch::kUInt8;
    TORCH_CHECK(t.scalar_type() == want, "RglMaterial::load: ", path_, ": field '", name, "' must be ",
                floating ? "floating (float16/32/64)" : "uint8", ", got ", t.scalar_type());
    bool ok = t.dim() == static_cast<int64_t>(shape.size());
    for (size_t d = 0; ok && d < shape.size(); ++d) ok = shape[d] < 0 || t.size(d) == shape[d];
    TORCH_CHECK(ok, "RglMaterial::load: ", path_, ": field '", name, "' has shape ", shape_string(t), ", expected ",
                layout);
    if (floating)
      TORCH_CHECK(torch::isfinite(t).all().item<bool>(), "RglMaterial::load: ", path_, ": field '", name,
                  "' holds NaN or Inf values");
    return t;
  }

 private:
  const std::string& path_;
  const std::map<std::string, torch::Tensor>& fields_;
};

// The 2D tables need two nodes per axis to interpolate.
void check_nodes_2d(const std::string& path, const char* name, const torch::Tensor& t) {
  TORCH_CHECK(t.size(-1) >= 2 && t.size(-2) >= 2, "RglMaterial::load: ", path, ": field '", name,
              "' needs at least 2 x 2 samples in its last two dimensions, got ", shape_string(t));
}

void check_increasing(const std::string& path, const char* name, const torch::Tensor& t) {
  TORCH_CHECK(t.size(0) >= 1, "RglMaterial::load: ", path, ": field '", name, "' is empty");
  if (t.size(0) > 1)
    TORCH_CHECK((t.slice(0, 1) > t.slice(0, 0, -1)).all().item<bool>(), "RglMaterial::load: ", path, ": field '", name,
                "' must be strictly increasing");
}

}  // namespace

void RglMaterial::Data::eval(const double* wi, const double* wo, double* out) const {
  double m[3] = {wi[0] + wo[0], wi[1] + wo[1], wi[2] + wo[2]};
  const double inv_len = 1.0 / std::sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2]);
  for (double& c : m) c *= inv_len;
  const double theta_i = elevation(wi[0], wi[1], wi[2]), phi_i = std::atan2(wi[1], wi[0]);
  const double theta_m = elevation(m[0], m[1], m[2]), phi_m = std::atan2(m[1], m[0]);
  const double u_i[2] = {theta2u(theta_i), phi2u(phi_i)};
  double u_m[2] = {theta2u(theta_m), phi2u(phi_m - phi_i)};
  u_m[1] -= std::floor(u_m[1]);  // phi_m - phi_i spans (-2pi, 2pi): wrap into one period

  const double params[2] = {phi_i, theta_i};
  const RglSliceWeights w = vndf.weights(params);  // rgb shares the (phi_i, theta_i) nodes
  const auto s = vndf.invert(w, u_m[0], u_m[1]);
  double scale = 1.0;
  if (jacobian) {
    const RglSliceWeights one = ndf.weights(nullptr);  // no parameters: the one slice
    scale = ndf.eval(one, u_m[0], u_m[1]) / (4.0 * sigma.eval(one, u_i[0], u_i[1]));
  }
  for (int c = 0; c < 3; ++c) out[c] = rgb.eval(w, s[0], s[1], c) * scale;
}

RglMaterial RglMaterial::load(const std::string& path) {
  const auto fields = read_tensor_file(path);
  const FieldChecker field(path, fields);
  const auto& theta_i = field.get("theta_i", true, {-1}, "[n_theta]");
  const auto& phi_i = field.get("phi_i", true, {-1}, "[n_phi]");
  check_increasing(path, "theta_i", theta_i);
  check_increasing(path, "phi_i", phi_i);
  const int64_t n_t = theta_i.size(0), n_p = phi_i.size(0);
  // Mitsuba treats n_phi <= 2 as isotropic; more needs its symmetry reduction, which den does not implement.
  TORCH_CHECK(n_p <= 2, "RglMaterial::load: ", path, ": field 'phi_i' has ", n_p,
              " entries: anisotropic materials are not supported (isotropic files have 1 or 2)");
  const auto& ndf = field.get("ndf", true, {-1, -1}, "[n_phi, n_theta]");
  const auto& sigma = field.get("sigma", true, {-1, -1}, "[n_phi, n_theta]");
  const auto& vndf = field.get("vndf", true, {n_p, n_t, -1, -1}, "[n_phi_i, n_theta_i, n_phi_m, n_theta_m]");
  const auto& lum = field.get("luminance", true, {n_p, n_t, -1, -1}, "[n_phi_i, n_theta_i, ny, nx]");
  const auto& rgb = field.get("rgb", true, {n_p, n_t, 3, lum.size(2), lum.size(3)},
                              "[n_phi_i, n_theta_i, 3, ny, nx] (ny, nx as in 'luminance')");
  const auto& description = field.get("description", false, {-1}, "[length]");
  const auto& jacobian = field.get("jacobian", false, {1}, "[1]");
  check_nodes_2d(path, "ndf", ndf);
  check_nodes_2d(path, "sigma", sigma);
  check_nodes_2d(path, "vndf", vndf);
  check_nodes_2d(path, "rgb", rgb);
  // eval divides by sigma (the projected area, positive for any direction above the horizon).
  TORCH_CHECK((sigma > 0).all().item<bool>(), "RglMaterial::load: ", path, ": field 'sigma' must be positive");
  TORCH_CHECK((vndf >= 0).all().item<bool>(), "RglMaterial::load: ", path, ": field 'vndf' must be >= 0");
  TORCH_CHECK((vndf.sum({2, 3}) > 0).all().item<bool>(), "RglMaterial::load: ", path,
              ": field 'vndf' has a (phi_i, theta_i) slice without mass: it cannot be inverted");

  const std::vector<std::vector<double>> params = {to_vector(phi_i), to_vector(theta_i)};
  auto data = std::make_shared<Data>();
  data->vndf = RglMarginal2D(to_vector(vndf), vndf.size(3), vndf.size(2), params, 1, true);
  data->rgb = RglMarginal2D(to_vector(rgb), rgb.size(4), rgb.size(3), params, 3, false);
  data->ndf = RglMarginal2D(to_vector(ndf), ndf.size(1), ndf.size(0), {}, 1, false);
  data->sigma = RglMarginal2D(to_vector(sigma), sigma.size(1), sigma.size(0), {}, 1, false);
  data->jacobian = jacobian[0].item<uint8_t>() != 0;

  RglMaterial material;
  material.data_ = std::move(data);
  material.ndf_table_ = ndf.clone();
  material.name_ = std::filesystem::path(path).stem().string();
  const auto* chars = reinterpret_cast<const char*>(description.data_ptr<uint8_t>());
  material.description_ = std::string(chars, chars + description.numel());
  material.source_ = path;
  return material;
}

torch::Tensor RglMaterial::eval(const torch::Tensor& wi, const torch::Tensor& wo) const {
  TORCH_CHECK(data_ != nullptr, "RglMaterial::eval: the material is not loaded (use RglMaterial::load)");
  check_shape(wi, "RglMaterial::eval: wi", {-1, 3}, "[k, 3]");
  check_shape(wo, "RglMaterial::eval: wo", {wi.size(0), 3}, "[k, 3] (k as in wi)");
  TORCH_CHECK(wi.scalar_type() == torch::kFloat64 && wo.scalar_type() == torch::kFloat64,
              "RglMaterial::eval: wi and wo must be float64, got ", wi.scalar_type(), " and ", wo.scalar_type());
  check_finite(wi, "RglMaterial::eval: wi");
  check_finite(wo, "RglMaterial::eval: wo");
  // Unit vectors: elevation() and the half vector assume them; 1e-6 admits float32-rounded input.
  for (const auto* w : {&wi, &wo}) {
    const auto err = (w->norm(2, 1) - 1.0).abs();
    TORCH_CHECK(w->size(0) == 0 || err.max().item<double>() <= 1e-6, "RglMaterial::eval: ", w == &wi ? "wi" : "wo",
                " [k, 3] must hold unit vectors (|w| - 1 up to ", w->size(0) ? err.max().item<double>() : 0.0, ")");
  }
  const auto a = wi.contiguous(), b = wo.contiguous();
  const int64_t k = a.size(0);
  auto out = torch::zeros({k, 3}, torch::kFloat64);
  const double* pa = a.data_ptr<double>();
  const double* pb = b.data_ptr<double>();
  double* po = out.data_ptr<double>();
  const Data& d = *data_;
  at::parallel_for(0, k, 2048, [&](int64_t begin, int64_t end) {
    for (int64_t p = begin; p < end; ++p) {
      const double* i = pa + 3 * p;
      const double* o = pb + 3 * p;
      if (i[2] <= 0.0 || o[2] <= 0.0) continue;  // one-sided: zero below (and on) the horizon, as Mitsuba
      d.eval(i, o, po + 3 * p);
      for (int c = 0; c < 3; ++c) po[3 * p + c] /= o[2];  // f_r cos(theta_o) -> f_r
    }
  });
  return out;
}

torch::Tensor RglMaterial::ndf(const torch::Tensor& theta_h) const {
  TORCH_CHECK(data_ != nullptr, "RglMaterial::ndf: the material is not loaded (use RglMaterial::load)");
  check_shape(theta_h, "RglMaterial::ndf: theta_h", {-1}, "[k]");
  TORCH_CHECK(theta_h.scalar_type() == torch::kFloat64, "RglMaterial::ndf: theta_h must be float64, got ",
              theta_h.scalar_type());
  check_finite(theta_h, "RglMaterial::ndf: theta_h");
  const auto t = theta_h.contiguous();
  auto out = torch::empty_like(t);
  const double* pt = t.data_ptr<double>();
  double* po = out.data_ptr<double>();
  const RglSliceWeights one = data_->ndf.weights(nullptr);
  for (int64_t p = 0; p < t.numel(); ++p) {
    // theta_h outside [0, pi/2] is held at the table's ends, as Mitsuba's clamp of u to [0, 1] does (the clamp
    // at 0 also keeps the square root real).
    const double u = theta2u(std::clamp(pt[p], 0.0, kPi / 2));
    po[p] = data_->ndf.eval(one, u, 0.0);  // row 0: the rows of an isotropic table repeat
  }
  return out;
}

}  // namespace den
