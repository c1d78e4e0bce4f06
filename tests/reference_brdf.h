#pragma once
// An independent reference of the reflectance model of docs/design.md 3 for the tests, in plain double arithmetic and
// without any den code: the NDF interpolant of a table, Lambda(theta_k) = integral of max(k.h, 0) D(h) dw_h and
// k_s = Lambda(n) by direct quadrature over theta_h and phi_h, and S(k) = (k.n) k_s / Lambda(k) with Lambda
// interpolated linearly in mu = cos(theta_k) between the n_t nodes mu_t = t / (n_t - 1), as the model tabulates
// it (den/brdf/shadowing.h). The quadrature differs from den's on purpose: den integrates phi in closed form and
// theta_h by 8-point Gauss-Legendre per table segment; this file integrates both numerically by composite
// Simpson, with breakpoints where the integrand is not smooth.
#include <algorithm>
#include <cmath>
#include <map>
#include <vector>

namespace den_ref {

constexpr double kPi = 3.14159265358979323846;
constexpr double kHalfPi = kPi / 2.0;

/// D at u = sqrt(theta_h / (pi/2)) of a table with samples at u_k = k / n_s: linear in u between samples,
/// flat past the last one.
inline double ndf_at_u(const std::vector<double>& D, double u) {
  const int n = static_cast<int>(D.size());
  const double t = u * n;
  if (t >= n - 1) return D[n - 1];
  const int k = static_cast<int>(std::floor(std::max(t, 0.0)));
  const double w = t - k;
  return (1.0 - w) * D[k] + w * D[k + 1];
}

/// D(theta_h) of the table.
inline double ndf_at(const std::vector<double>& D, double theta_h) {
  return ndf_at_u(D, std::sqrt(std::max(theta_h, 0.0) / kHalfPi));
}

/// Composite Simpson over [a, b] with `panels` panels of two sub-intervals each.
template <class F>
double simpson(const F& f, double a, double b, int panels) {
  if (!(b > a)) return 0.0;
  const int n = 2 * panels;
  const double h = (b - a) / n;
  double s = f(a) + f(b);
  for (int i = 1; i < n; ++i) s += (i % 2 == 1 ? 4.0 : 2.0) * f(a + i * h);
  return s * h / 3.0;
}

struct Quadrature {
  int u_panels = 16;     ///< Simpson panels per table segment (and per piece of a split segment)
  int phi_panels = 64;   ///< Simpson panels over the lit arc of phi_h
  int first_segment_panels = 0;  ///< panels for segment 0 when > 0 (a delta-like lobe lives there alone)
};

/// Integral over phi_h in [0, 2 pi) of max(k.h, 0), k = (sin_k, 0, cos_k), h at (theta_h, phi_h).
inline double phi_integral(double sin_k, double cos_k, double theta_h, int panels) {
  const double sh = std::sin(theta_h), ch = std::cos(theta_h);
  auto kh = [&](double phi) { return sin_k * sh * std::cos(phi) + cos_k * ch; };
  // k.h is even in phi and falls monotonically over [0, pi]: the lit part of [0, pi] is [0, end], found by
  // bisection (k.h is continuous, positive at lo, negative at hi); the integrand is smooth on it.
  double end = kPi;
  if (kh(kPi) < 0.0) {
    if (kh(0.0) <= 0.0) return 0.0;
    double lo = 0.0, hi = kPi;
    for (;;) {
      const double mid = 0.5 * (lo + hi);
      if (mid <= lo || mid >= hi) break;  // lo and hi are adjacent doubles
      (kh(mid) >= 0.0 ? lo : hi) = mid;
    }
    end = lo;
  }
  return 2.0 * simpson([&](double p) { return std::max(kh(p), 0.0); }, 0.0, end, panels);
}

/// Lambda at cos(theta_k) = mu: integral over the hemisphere of h of max(k.h, 0) D(theta_h), in
/// u = sqrt(theta_h / (pi/2)): dw_h = sin(theta_h) dtheta_h dphi_h, dtheta_h = pi u du. At mu = 1 it is k_s.
inline double lambda_integral(const std::vector<double>& D, double mu, const Quadrature& q = {}) {
  mu = std::clamp(mu, 0.0, 1.0);
  const double sin_k = std::sqrt(1.0 - mu * mu), theta_k = std::acos(mu);
  const int n = static_cast<int>(D.size());
  auto f = [&](double u) {
    const double theta_h = kHalfPi * u * u;
    return ndf_at_u(D, u) * std::sin(theta_h) * phi_integral(sin_k, mu, theta_h, q.phi_panels) * kPi * u;
  };
  // Breakpoints: the table samples (the interpolant has a kink at each) and u_rim, where the lit arc starts to
  // shrink (theta_h = pi/2 - theta_k, h on the rim of k's hemisphere: the phi integral is not smooth there).
  const double u_rim = std::sqrt(std::max(kHalfPi - theta_k, 0.0) / kHalfPi);
  double total = 0.0;
  for (int k = 0; k < n; ++k) {
    const double a = static_cast<double>(k) / n, b = (k == n - 1) ? 1.0 : static_cast<double>(k + 1) / n;
    const bool zero = D[k] == 0.0 && (k == n - 1 || D[k + 1] == 0.0);
    if (zero) continue;  // the interpolant vanishes on the whole segment
    const int panels = (k == 0 && q.first_segment_panels > 0) ? q.first_segment_panels : q.u_panels;
    if (u_rim > a && u_rim < b) {
      total += simpson(f, a, u_rim, panels) + simpson(f, u_rim, b, panels);
    } else {
      total += simpson(f, a, b, panels);
    }
  }
  return total;
}

/// S of one table, with Lambda computed at the n_t nodes on demand (cached) and interpolated in mu.
class Shadowing {
 public:
  Shadowing(std::vector<double> D, int n_t, Quadrature q = {}) : D_(std::move(D)), n_t_(n_t), q_(q) {}

  double lambda_node(int t) {
    auto it = cache_.find(t);
    if (it != cache_.end()) return it->second;
    const double mu = static_cast<double>(t) / (n_t_ - 1);
    return cache_[t] = lambda_integral(D_, mu, q_);
  }
  double ks() { return lambda_node(n_t_ - 1); }  // Lambda(n) = integral of (h.n) D dw_h = k_s (Eq. 3)

  /// Lambda at mu, linear in mu between the nodes.
  double lambda(double mu) {
    const double t = std::clamp(mu, 0.0, 1.0) * (n_t_ - 1);
    const int i = std::min(static_cast<int>(std::floor(t)), n_t_ - 1);
    if (i == n_t_ - 1) return lambda_node(i);
    const double w = t - i;
    return (1.0 - w) * lambda_node(i) + w * lambda_node(i + 1);
  }
  /// S(k) = (k.n) k_s / Lambda(k) at mu = k.n.
  double S(double mu) { return std::clamp(mu, 0.0, 1.0) * ks() / lambda(mu); }

 private:
  std::vector<double> D_;
  int n_t_;
  Quadrature q_;
  std::map<int, double> cache_;
};

/// Normalised Beckmann NDF, exp(-tan^2 / alpha^2) / (pi alpha^2 cos^4); 0 at theta_h = pi/2.
inline double beckmann(double theta_h, double alpha) {
  const double c = std::cos(theta_h);
  if (c <= 0.0) return 0.0;
  const double t2 = std::tan(theta_h) * std::tan(theta_h);
  return std::exp(-t2 / (alpha * alpha)) / (kPi * alpha * alpha * c * c * c * c);
}

/// Normalised GGX NDF, alpha^2 / (pi (alpha^2 cos^2 + sin^2)^2).
inline double ggx(double theta_h, double alpha) {
  const double c = std::cos(theta_h), s = std::sin(theta_h);
  const double d = alpha * alpha * c * c + s * s;
  return alpha * alpha / (kPi * d * d);
}

/// The table of an analytic lobe at the n_s sample angles theta_k = (pi/2) (k / n_s)^2, times scale.
template <class Lobe>
std::vector<double> tabulate(int n_s, const Lobe& lobe, double scale = 1.0) {
  std::vector<double> D(n_s);
  for (int k = 0; k < n_s; ++k) {
    const double u = static_cast<double>(k) / n_s;
    D[k] = scale * lobe(kHalfPi * u * u);
  }
  return D;
}

}  // namespace den_ref
