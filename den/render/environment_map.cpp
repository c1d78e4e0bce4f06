#include <den/render/environment_map.h>
#include <den/util/tensor_options.h>

#include <den/io/exr.h>
#include <den/io/files.h>
#include <den/io/rgbe.h>

#include <cmath>

namespace den {
namespace {


/// Inclusive CDF of non-negative weights [..., n] along the last dim; a zero row becomes uniform.
torch::Tensor cdf_of(const torch::Tensor& w) {
  auto total = w.sum(-1, true);
  auto n = static_cast<double>(w.size(-1));
  auto p = torch::where(total > 0, w / total.clamp_min(1e-300), torch::full_like(w, 1.0 / n));
  auto cdf = p.cumsum(-1);
  cdf.select(-1, w.size(-1) - 1).fill_(1.0);  // exactly 1 at the end, whatever the rounding
  return cdf;
}

}  // namespace

EnvironmentMap EnvironmentMap::read(const std::string& path) {
  const std::string ext = lower_extension(path);
  torch::Tensor rgb;
  if (ext == "exr") {
    rgb = read_exr(path).rgb(path);
  } else if (ext == "hdr") {
    rgb = read_rgbe(path);
  } else {
    TORCH_CHECK(false, path, ": an environment map must be OpenEXR (.exr) or Radiance (.hdr), got '.", ext, "'");
  }
  return EnvironmentMap(rgb, path);
}

EnvironmentMap::EnvironmentMap(const torch::Tensor& radiance, const std::string& source) : source_(source) {
  TORCH_CHECK(radiance.dim() == 3 && radiance.size(2) == 3, source, ": expected radiance [H, W, 3], got ",
              radiance.sizes());
  const int64_t H = radiance.size(0), W = radiance.size(1);
  TORCH_CHECK(H >= 1 && W == 2 * H, source, ": not a lat-long map: expected width = 2 x height, got ", W, " x ", H);
  radiance_ = radiance.to(torch::kFloat64).contiguous();
  const int64_t bad = (~torch::isfinite(radiance_)).sum().item<int64_t>();
  TORCH_CHECK(bad == 0, source, ": ", bad, " radiance values are NaN or Inf; expected finite radiance");
  const int64_t negative = (radiance_ < 0).sum().item<int64_t>();
  TORCH_CHECK(negative == 0, source, ": ", negative, " radiance values are negative; expected radiance >= 0");
  auto lum = 0.2126 * radiance_.select(2, 0) + 0.7152 * radiance_.select(2, 1) + 0.0722 * radiance_.select(2, 2);
  auto theta = (torch::arange(H, kF64) + 0.5) * (M_PI / H);
  auto w = lum * torch::sin(theta).unsqueeze(1);  // [H, W]
  if (w.sum().item<double>() <= 0) w = torch::sin(theta).unsqueeze(1).expand({H, W}).clone();  // black: by area
  p_pixel_ = (w / w.sum()).reshape(-1).contiguous();
  cdf_ = cdf_of(p_pixel_).contiguous();
}

EnvironmentMap EnvironmentMap::constant(const std::array<double, 3>& value, int64_t height) {
  auto rgb = torch::tensor({value[0], value[1], value[2]}, kF64).expand({height, 2 * height, 3}).contiguous();
  return EnvironmentMap(rgb, "constant environment");
}

torch::Tensor EnvironmentMap::pixel_of(const torch::Tensor& d_in) const {
  TORCH_CHECK(d_in.dim() == 2 && d_in.size(1) == 3, "EnvironmentMap: directions expected [k, 3], got ", d_in.sizes());
  auto d = d_in.to(torch::kFloat64);
  const int64_t H = height(), W = width();
  auto theta = torch::acos(d.select(1, 1).clamp(-1.0, 1.0));
  auto phi = torch::atan2(d.select(1, 0), d.select(1, 2));  // (-pi, pi]
  phi = torch::where(phi < 0, phi + 2 * M_PI, phi);
  auto r = (theta * (H / M_PI)).floor().clamp(0, H - 1).to(torch::kInt64);
  auto c = (phi * (W / (2 * M_PI))).floor().clamp(0, W - 1).to(torch::kInt64);
  return r * W + c;
}

torch::Tensor EnvironmentMap::eval(const torch::Tensor& directions) const {
  return radiance_.view({-1, 3}).index_select(0, pixel_of(directions));
}

torch::Tensor EnvironmentMap::pdf(const torch::Tensor& directions) const {
  auto d = directions.to(torch::kFloat64);
  auto sin_theta = torch::sqrt((1.0 - d.select(1, 1) * d.select(1, 1)).clamp_min(0.0));
  const double scale = static_cast<double>(height() * width()) / (2.0 * M_PI * M_PI);
  // At the poles sin theta -> 0 while p_pixel ~ sin(theta_centre) > 0: the pdf is finite away from the exact pole.
  return p_pixel_.index_select(0, pixel_of(d)) * scale / sin_theta.clamp_min(1e-12);
}

EnvironmentSamples EnvironmentMap::sample(const torch::Tensor& u_in) const {
  TORCH_CHECK(u_in.dim() == 2 && u_in.size(1) == 2, "EnvironmentMap::sample: u expected [k, 2], got ", u_in.sizes());
  auto u = u_in.to(torch::kFloat64).clamp(0.0, 1.0 - 1e-12);
  const int64_t H = height(), W = width();
  auto u0 = u.select(1, 0).contiguous(), u1 = u.select(1, 1);
  auto pixel = torch::searchsorted(cdf_, u0, false, true).clamp(0, H * W - 1);  // first pixel with cdf > u0
  auto lo = torch::where(pixel > 0, cdf_.index_select(0, (pixel - 1).clamp_min(0)), torch::zeros_like(u0));
  auto hi = cdf_.index_select(0, pixel);
  auto fv = ((u0 - lo) / (hi - lo).clamp_min(1e-300)).clamp(0.0, 1.0 - 1e-9);
  auto fu = u1;
  auto r = torch::div(pixel, W, "floor"), c = pixel - r * W;
  auto theta = (r.to(torch::kFloat64) + fv) * (M_PI / H);
  auto phi = (c.to(torch::kFloat64) + fu) * (2 * M_PI / W);
  auto st = torch::sin(theta);
  EnvironmentSamples s;
  s.directions = torch::stack({st * torch::sin(phi), torch::cos(theta), st * torch::cos(phi)}, 1);
  const double scale = static_cast<double>(H * W) / (2.0 * M_PI * M_PI);
  s.pdf = p_pixel_.index_select(0, r * W + c) * scale / st.clamp_min(1e-12);
  s.radiance = radiance_.view({-1, 3}).index_select(0, r * W + c);
  return s;
}

}  // namespace den
