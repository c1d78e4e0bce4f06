// Cook-Torrance with a Beckmann NDF, exact Smith G1 and Schlick Fresnel (den/brdf/cook_torrance.h).
#include <den/brdf/cook_torrance.h>

#include <den/brdf/brdf_options.h>
#include <den/brdf/fresnel.h>
#include <den/util/checks.h>

#include <ATen/Parallel.h>

#include <cmath>

namespace den {
namespace {

// sin(theta) is floored here so a = cos / (alpha sin) stays finite at the normal (sin = 0): there a ~ 1e12 /
// alpha, erf(a) = 1 and exp(-a^2) = 0 in float64, which is the limit G1 / cos = 1.
constexpr double kMinSine = 1e-12;

// cook_torrance_specular's lobe with F = 1, one observation at a time, for the fused kernels below: the same
// expressions, clamps and floors as the tensor form.
inline double lobe(double alpha, double cos_i, double cos_o, double cos_h) {
  const double a2 = alpha * alpha;
  auto g1_over_cos = [&](double cos_k) {
    const double c = std::min(std::max(cos_k, 0.0), 1.0);
    const double s = std::sqrt(std::max(1.0 - c * c, 0.0));
    const double t = c / (alpha * std::max(s, kMinSine));
    return 2.0 / (c * (1.0 + std::erf(t)) + alpha * s * std::exp(-t * t) / std::sqrt(M_PI));
  };
  const double h = std::min(std::max(cos_h, kMinCosine), 1.0), h2 = h * h;
  const double D = std::exp(-((1.0 - h2) / h2) / a2) / (M_PI * a2 * h2 * h2);
  return D * g1_over_cos(cos_i) * g1_over_cos(cos_o) / 4.0;
}

}  // namespace

torch::Tensor cook_torrance_specular(const torch::Tensor& cos_i, const torch::Tensor& cos_o,
                                     const torch::Tensor& cos_h, const torch::Tensor& cos_d,
                                     const torch::Tensor& alpha, const torch::Tensor& f0) {
  TORCH_CHECK(cos_i.is_floating_point(), "cook_torrance_specular: cos_i must be floating, got ",
              cos_i.scalar_type());
  auto alpha_t = alpha.to(cos_i.scalar_type());
  auto a2 = alpha_t * alpha_t;
  // Normalised Beckmann NDF (den::beckmann_ndf's lobe). h.n is floored at kMinCosine (brdf_options.h): there
  // tan^2 = 1e6 and exp(-tan^2 / alpha^2) underflows to 0, the lobe's limit at theta_h = pi/2.
  auto ch = cos_h.clamp(kMinCosine, 1.0);
  auto ch2 = ch * ch;
  auto tan2 = (1.0 - ch2) / ch2;
  auto D = torch::exp(-tan2 / a2) / (M_PI * a2 * ch2 * ch2);
  // Smith G1 of the Beckmann NDF over (k.n), exact erf form: G1 = 2 / (1 + erf(a) + exp(-a^2) / (a sqrt(pi)))
  // with a = cos / (alpha sin), so G1 / cos = 2 / (cos (1 + erf(a)) + alpha sin exp(-a^2) / sqrt(pi)): finite at
  // cos = 0 (-> 2 sqrt(pi) / alpha) and exactly 1 at the normal, no floor on cos needed.
  auto g1_over_cos = [&](const torch::Tensor& cos_k) {
    auto c = cos_k.clamp(0.0, 1.0);
    auto s = torch::sqrt((1.0 - c * c).clamp_min(0.0));
    auto a = c / (alpha_t * s.clamp_min(kMinSine));
    return 2.0 / (c * (1.0 + torch::erf(a)) + alpha_t * s * torch::exp(-a * a) / std::sqrt(M_PI));
  };
  // i.h clamped into [0, 1] as the other cosines: the callers' cosines are not clamped.
  auto F = schlick_fresnel(f0, schlick_weight(cos_d.clamp(0.0, 1.0)));
  return D * g1_over_cos(cos_i) * g1_over_cos(cos_o) * F.to(cos_i.scalar_type()) / 4.0;
}

torch::Tensor cook_torrance_lobe_moments(const torch::Tensor& cos_i, const torch::Tensor& cos_o,
                                        const torch::Tensor& cos_h, const torch::Tensor& alphas,
                                        const torch::Tensor& w1, const torch::Tensor& w2) {
  for (const auto* t : {&cos_i, &cos_o, &cos_h})
    TORCH_CHECK(t->defined() && t->dim() == 1 && t->size(0) == cos_i.size(0) && t->scalar_type() == torch::kFloat64 &&
                    t->device().is_cpu(),
                "cook_torrance_lobe_moments: the cosines must be float64 CPU [n] of one length, got ",
                t->defined() ? shape_string(*t) : std::string("undefined"));
  const int64_t n = cos_i.size(0);
  TORCH_CHECK(alphas.dim() == 1 && alphas.scalar_type() == torch::kFloat64 && alphas.device().is_cpu(),
              "cook_torrance_lobe_moments: alphas must be float64 CPU [G], got ", shape_string(alphas));
  for (const auto* t : {&w1, &w2})
    TORCH_CHECK(t->dim() == 2 && t->size(0) == n && t->scalar_type() == torch::kFloat64 && t->device().is_cpu(),
                "cook_torrance_lobe_moments: w1 and w2 must be float64 CPU [n, K] with n = ", n, ", got ",
                shape_string(*t));
  auto ci_t = cos_i.contiguous(), co_t = cos_o.contiguous(), ch_t = cos_h.contiguous(), al_t = alphas.contiguous();
  auto w1_t = w1.contiguous(), w2_t = w2.contiguous();
  const int64_t G = al_t.size(0), K1 = w1_t.size(1), K2 = w2_t.size(1), K = K1 + K2;
  // Fixed chunks of observations, each summed into its own row, then the rows summed in order: the result does
  // not depend on the thread count.
  constexpr int64_t kChunk = 2048;
  const int64_t n_chunks = std::max<int64_t>(1, (n + kChunk - 1) / kChunk);
  auto partial = torch::zeros({n_chunks, G, K}, ci_t.options());
  const double *ci = ci_t.data_ptr<double>(), *co = co_t.data_ptr<double>(), *ch = ch_t.data_ptr<double>();
  const double *al = al_t.data_ptr<double>(), *v1 = w1_t.data_ptr<double>(), *v2 = w2_t.data_ptr<double>();
  double* out = partial.data_ptr<double>();
  // The lobe one element at a time (lobe() above): cook_torrance_specular's tensor form makes
  // ~25 passes with temporaries, and the products with w that followed it woke BLAS threads that spun against
  // torch's own; together they dominated DSC's fit.
  at::parallel_for(0, n_chunks * G, 1, [&](int64_t begin, int64_t end) {
    for (int64_t task = begin; task < end; ++task) {
      const int64_t chunk = task / G, g = task % G;
      double* acc = out + (chunk * G + g) * K;
      for (int64_t j = chunk * kChunk, j_end = std::min(n, j + kChunk); j < j_end; ++j) {
        const double b = lobe(al[g], ci[j], co[j], ch[j]), b2 = b * b;
        for (int64_t k = 0; k < K1; ++k) acc[k] += b * v1[j * K1 + k];
        for (int64_t k = 0; k < K2; ++k) acc[K1 + k] += b2 * v2[j * K2 + k];
      }
    }
  });
  return partial.sum(0);
}

torch::Tensor cook_torrance_point_sse(const std::array<torch::Tensor, 4>& cos, const torch::Tensor& R,
                                      const torch::Tensor& Y, const torch::Tensor& kd, const torch::Tensor& ks,
                                      const torch::Tensor& alpha, const torch::Tensor& f0) {
  TORCH_CHECK(R.dim() == 3 && Y.sizes() == R.sizes() && R.scalar_type() == torch::kFloat64 &&
                  Y.scalar_type() == torch::kFloat64 && R.device().is_cpu() && Y.device().is_cpu(),
              "cook_torrance_point_sse: R and Y must be float64 CPU [n_p, m, C] of one shape, got ", shape_string(R),
              " and ", shape_string(Y));
  const int64_t n_p = R.size(0), m = R.size(1), C = R.size(2);
  for (const auto& t : cos)
    TORCH_CHECK(t.dim() == 2 && t.size(0) == n_p && t.size(1) == m && t.scalar_type() == torch::kFloat64,
                "cook_torrance_point_sse: each cosine must be float64 [n_p, m] = [", n_p, ", ", m, "], got ",
                shape_string(t));
  const int64_t K = alpha.size(0);
  TORCH_CHECK(alpha.dim() == 1 && f0.dim() == 1 && f0.size(0) == K && kd.dim() == 2 && kd.size(0) == K &&
                  kd.size(1) == C && ks.sizes() == kd.sizes(),
              "cook_torrance_point_sse: kd, ks must be [K, C] = [", K, ", ", C, "] and alpha, f0 [K], got kd ",
              shape_string(kd), ", ks ", shape_string(ks), ", f0 ", shape_string(f0));
  auto f64 = [](const torch::Tensor& t) { return t.to(torch::kFloat64).contiguous(); };
  auto ci_t = f64(cos[0]), co_t = f64(cos[1]), ch_t = f64(cos[2]), cd_t = f64(cos[3]);
  auto R_t = f64(R), Y_t = f64(Y), kd_t = f64(kd), ks_t = f64(ks), al_t = f64(alpha), f0_t = f64(f0);
  auto out = torch::zeros({K, n_p}, R_t.options());
  const double *ci = ci_t.data_ptr<double>(), *co = co_t.data_ptr<double>(), *ch = ch_t.data_ptr<double>();
  const double *cd = cd_t.data_ptr<double>(), *Rv = R_t.data_ptr<double>(), *Yv = Y_t.data_ptr<double>();
  const double *kdv = kd_t.data_ptr<double>(), *ksv = ks_t.data_ptr<double>(), *al = al_t.data_ptr<double>();
  const double* f0v = f0_t.data_ptr<double>();
  double* o = out.data_ptr<double>();
  // One (point, BRDF) pair at a time (lobe() above); each sum runs over one point's
  // observations in order, so the result does not depend on the thread count.
  at::parallel_for(0, n_p, 64, [&](int64_t begin, int64_t end) {
    for (int64_t p = begin; p < end; ++p)
      for (int64_t k = 0; k < K; ++k) {
        const double F0 = f0v[k];
        double sse = 0;
        for (int64_t j = 0; j < m; ++j) {
          const int64_t e = p * m + j;
          // i.h clamped into [0, 1] as cook_torrance_specular does.
          const double F = schlick_fresnel(F0, schlick_weight(std::min(std::max(cd[e], 0.0), 1.0)));
          const double spec = lobe(al[k], ci[e], co[e], ch[e]) * F;
          for (int64_t c = 0; c < C; ++c) {
            const double r = (kdv[k * C + c] / M_PI + ksv[k * C + c] * spec) * Rv[e * C + c] - Yv[e * C + c];
            sse += r * r;
          }
        }
        o[k * n_p + p] = sse;
      }
  });
  return out;
}

std::array<torch::Tensor, 4> dsc_cosines(const torch::Tensor& P) {
  TORCH_CHECK(P.defined() && P.dim() >= 1 && (P.size(-1) == 4 || P.size(-1) == 1),
              "dsc_cosines: P must be [..., 4] (i.n, o.n, h.n, i.h) or [..., 1] (i.n, co-located), got ",
              P.defined() ? shape_string(P) : std::string("undefined"));
  auto Pc = P.clamp(0.0, 1.0);
  if (P.size(-1) == 1) {
    auto ci = Pc.select(-1, 0);
    // Co-located: i = o = h, so o.n = h.n = i.n and i.h = 1 (F = F0).
    return {ci, ci, ci, torch::ones_like(ci)};
  }
  return {Pc.select(-1, 0), Pc.select(-1, 1), Pc.select(-1, 2), Pc.select(-1, 3)};
}

}  // namespace den
