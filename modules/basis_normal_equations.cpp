// Per-point normal equations under fixed bases (modules/basis_normal_equations.h): the CPU kernel.
#include <den/modules/basis_normal_equations.h>

#include <den/brdf/microfacet.h>
#include <den/modules/detail/basis_kernel.h>
#include <den/util/checks.h>

#include <ATen/Parallel.h>

#include <vector>

namespace den {
namespace {
template <typename scalar_t>
struct NormalEquationArgs {
  detail::BasisView<scalar_t> view;
  const scalar_t* radiance;  // [n_p, m, C]
  const scalar_t* target;    // [n_p, m, C]
  const double* validation;  // [m] or null
  double *H, *g, *c;         // [n_p, n_c, n_c], [n_p, n_c], [n_p]
  double *Hv, *gv, *cv;      // the validation columns' (null without them)
};

/// Adds one observation's R (R[c * C + col]) and I to a point's sums.
template <int64_t kC>
DEN_ALWAYS_INLINE void add_observation(int64_t n_c, const double* R, const double* I, double* H, double* g,
                                       double* c) {
  for (int64_t a = 0; a < n_c; ++a) {
    for (int64_t b = a; b < n_c; ++b) {  // the upper triangle; mirrored once per point
      double s = 0;
      for (int64_t col = 0; col < kC; ++col) s += R[a * kC + col] * R[b * kC + col];
      H[a * n_c + b] += s;
    }
    double s = 0;
    for (int64_t col = 0; col < kC; ++col) s += R[a * kC + col] * I[col];
    g[a] += s;
  }
  for (int64_t col = 0; col < kC; ++col) *c += I[col] * I[col];
}

void mirror_upper(int64_t n_c, double* H) {
  for (int64_t a = 0; a < n_c; ++a)
    for (int64_t b = 0; b < a; ++b) H[a * n_c + b] = H[b * n_c + a];
}

template <typename scalar_t, int64_t kC>
struct NormalEquationPoints {
  static DEN_ALWAYS_INLINE void run(const NormalEquationArgs<scalar_t>& a, int64_t begin, int64_t end) {
    const auto& view = a.view;
    const int64_t n_c = view.n_c, m = view.m, K = view.nc3();
    std::vector<scalar_t> rho(view.kp()), w1(view.kp());
    std::vector<double> R(K), zero(K, 0.0);
    for (int64_t x = begin; x < end; ++x) {
      double* H = a.H + x * n_c * n_c;
      double* g = a.g + x * n_c;
      double* Hv = a.Hv ? a.Hv + x * n_c * n_c : nullptr;
      double* gv = a.gv ? a.gv + x * n_c : nullptr;
      for (int64_t j = 0; j < m; ++j) {
        const int64_t obs = x * m + j;
        const scalar_t* r = a.radiance + obs * kC;
        double I[kC];
        for (int64_t col = 0; col < kC; ++col) I[col] = a.target[obs * kC + col];
        const double* Rj = zero.data();  // unlit or masked: R = 0, the pixel still counts in c
        if (detail::any_light<kC>(r)) {
          int64_t k0;
          scalar_t t;
          view.eval(obs, rho.data(), w1.data(), k0, t);
          for (int64_t k = 0; k < K; ++k) R[k] = double(r[k % kC]) * double(rho[k]);
          Rj = R.data();
        }
        add_observation<kC>(n_c, Rj, I, H, g, a.c + x);
        if (Hv && a.validation[j] != 0) add_observation<kC>(n_c, Rj, I, Hv, gv, a.cv + x);
      }
      mirror_upper(n_c, H);
      if (Hv) mirror_upper(n_c, Hv);
    }
  }
};
}  // namespace

BasisNormalEquationSplit basis_normal_equations(const TabulatedSvbrdf& model, const PreparedObservations& obs_in,
                                                const torch::Tensor& validation_columns) {
  model.check_terms(obs_in.terms, "basis_normal_equations");
  const auto obs = obs_in.dtype() == model.dtype() ? obs_in : obs_in.to(model.dtype());
  const int64_t n_p = obs.n_p(), m = obs.m(), n_c = model.n_c(), C = model.channels();
  TORCH_CHECK(obs.channels() == C, "basis_normal_equations: the observations have ", obs.channels(),
              " channels, the model ", C);
  const bool split = validation_columns.defined();
  torch::Tensor val;
  if (split) {
    check_shape(validation_columns, "validation_columns", {m}, "[m], one entry per image");
    val = validation_columns.to(torch::kFloat64).contiguous();
  }
  const auto f64 = torch::dtype(torch::kFloat64);
  BasisNormalEquationSplit out;
  out.all = {torch::zeros({n_p, n_c, n_c}, f64), torch::zeros({n_p, n_c}, f64), torch::zeros({n_p}, f64)};
  if (split)
    out.validation = {torch::zeros({n_p, n_c, n_c}, f64), torch::zeros({n_p, n_c}, f64), torch::zeros({n_p}, f64)};
  const auto B = model.basis().detach();
  AT_DISPATCH_FLOATING_TYPES(B.scalar_type(), "basis_normal_equations", [&] {
    std::vector<torch::Tensor> keep;
    auto rc = obs.radiance.contiguous();
    auto ic = obs.target.contiguous();
    const NormalEquationArgs<scalar_t> args{
        detail::make_basis_view<scalar_t>(B, model.f0(), obs.terms, model.shadow(), keep),
        rc.data_ptr<scalar_t>(),
        ic.data_ptr<scalar_t>(),
        split ? val.data_ptr<double>() : nullptr,
        out.all.H.data_ptr<double>(),
        out.all.g.data_ptr<double>(),
        out.all.c.data_ptr<double>(),
        split ? out.validation.H.data_ptr<double>() : nullptr,
        split ? out.validation.g.data_ptr<double>() : nullptr,
        split ? out.validation.c.data_ptr<double>() : nullptr};
    at::parallel_for(0, n_p, 16, [&](int64_t begin, int64_t end) {
      detail::run_for_channels<NormalEquationPoints, scalar_t>(C, args, begin, end);
    });
  });
  return out;
}

}  // namespace den
