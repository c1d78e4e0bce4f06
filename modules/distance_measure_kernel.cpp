// CPU kernels of the Distance-Measure layer (Eq. 9) and its backward for B*.
#include <den/util/checks.h>
#include <den/modules/detail/basis_kernel.h>
#include <den/modules/detail/kernels.h>

#include <ATen/Parallel.h>

#include <algorithm>
#include <vector>

namespace den {
namespace {
// A point with no valid observation has a zero numerator too: the floor gives d = 0 there instead of 0 / 0.
constexpr double kMinWeightSum = 1e-30;

void check_dm_inputs(const torch::Tensor& B, const torch::Tensor& f0, const ObservationTerms& terms,
                     const torch::Tensor& rho_obs, const torch::Tensor& dm_weight) {
  check_basis(B, f0, terms.options);
  check_shape(rho_obs, "rho_obs", {terms.n_p(), terms.m(), B.size(2)}, "[n_p, m, C] matching the terms and B");
  check_shape(dm_weight, "dm_weight", {terms.n_p(), terms.m()}, "[n_p, m] matching the terms");
  check_same_dtype(rho_obs, "rho_obs", B, "B");
  check_same_dtype(dm_weight, "dm_weight", B, "B");
}
}  // namespace

torch::Tensor distance_measure_forward(const torch::Tensor& B, const torch::Tensor& f0, const ObservationTerms& terms,
                                       const ShadowTables& st, const torch::Tensor& rho_obs,
                                       const torch::Tensor& dm_weight) {
  check_dm_inputs(B, f0, terms, rho_obs, dm_weight);
  const int64_t n_p = terms.n_p(), m = terms.m(), C = B.size(2), n_c = B.size(1);
  auto out = torch::zeros({n_p, n_c}, B.options());
  AT_DISPATCH_FLOATING_TYPES(B.scalar_type(), "distance_measure_forward", [&] {
    std::vector<torch::Tensor> keep;
    auto view = detail::make_basis_view<scalar_t>(B, f0, terms, st, keep);
    auto oc = rho_obs.contiguous();
    auto wc = dm_weight.contiguous();
    const scalar_t* op = oc.data_ptr<scalar_t>();
    const scalar_t* wp = wc.data_ptr<scalar_t>();
    scalar_t* dp = out.data_ptr<scalar_t>();
    const int64_t K = view.nc3();
    at::parallel_for(0, n_p, 16, [&](int64_t begin, int64_t end) {
      std::vector<scalar_t> rho(K), w1(K);
      for (int64_t x = begin; x < end; ++x) {
        scalar_t wsum = 0;
        scalar_t* dx = dp + x * n_c;
        for (int64_t j = 0; j < m; ++j) {
          const int64_t obs = x * m + j;
          const scalar_t w = wp[obs];
          if (w == scalar_t(0)) continue;
          wsum += w;
          int64_t k0;
          scalar_t t;
          view.eval(obs, rho.data(), w1.data(), k0, t);
          for (int64_t c = 0; c < n_c; ++c) {
            scalar_t s = 0;
            for (int64_t col = 0; col < C; ++col) {
              const scalar_t e = rho[c * C + col] - op[obs * C + col];
              s += e * e;
            }
            dx[c] += w * s;
          }
        }
        const scalar_t inv = scalar_t(1) / std::max<scalar_t>(wsum, scalar_t(kMinWeightSum));
        for (int64_t c = 0; c < n_c; ++c) dx[c] *= inv;
      }
    });
  });
  return out;
}

torch::Tensor distance_measure_backward(const torch::Tensor& grad_out, const torch::Tensor& B,
                                        const torch::Tensor& f0, const ObservationTerms& terms,
                                        const ShadowTables& st, const torch::Tensor& rho_obs,
                                        const torch::Tensor& dm_weight) {
  check_dm_inputs(B, f0, terms, rho_obs, dm_weight);
  const int64_t n_p = terms.n_p(), m = terms.m(), C = B.size(2), n_c = B.size(1);
  check_shape(grad_out, "grad_out", {n_p, n_c}, "[n_p, n_c] like the layer's output");
  const int64_t blocks = detail::reduction_blocks(n_p);
  const int64_t B_size = B.numel();
  auto partial = torch::zeros({blocks, B_size}, B.options());
  AT_DISPATCH_FLOATING_TYPES(B.scalar_type(), "distance_measure_backward", [&] {
    std::vector<torch::Tensor> keep;
    auto view = detail::make_basis_view<scalar_t>(B, f0, terms, st, keep);
    auto oc = rho_obs.contiguous();
    auto wc = dm_weight.contiguous();
    auto gc = grad_out.to(B.scalar_type()).contiguous();
    const scalar_t* op = oc.data_ptr<scalar_t>();
    const scalar_t* wp = wc.data_ptr<scalar_t>();
    const scalar_t* gp = gc.data_ptr<scalar_t>();
    scalar_t* pp = partial.data_ptr<scalar_t>();
    const int64_t K = view.nc3(), n_s = view.n_s;
    const int64_t per_block = (n_p + blocks - 1) / blocks;
    at::parallel_for(0, blocks, 1, [&](int64_t b_begin, int64_t b_end) {
      std::vector<scalar_t> rho(K), w1(K);
      for (int64_t b = b_begin; b < b_end; ++b) {
        scalar_t* acc = pp + b * B_size;
        const int64_t x_end = std::min(n_p, (b + 1) * per_block);
        for (int64_t x = b * per_block; x < x_end; ++x) {
          scalar_t wsum = 0;
          for (int64_t j = 0; j < m; ++j) wsum += wp[x * m + j];
          if (wsum == scalar_t(0)) continue;
          const scalar_t inv = scalar_t(1) / std::max<scalar_t>(wsum, scalar_t(kMinWeightSum));
          const scalar_t* gx = gp + x * n_c;
          for (int64_t j = 0; j < m; ++j) {
            const int64_t obs = x * m + j;
            const scalar_t w = wp[obs];
            if (w == scalar_t(0)) continue;
            int64_t k0;
            scalar_t t;
            view.eval(obs, rho.data(), w1.data(), k0, t);
            scalar_t* a0 = acc + k0 * K;
            scalar_t* a1 = acc + (k0 + 1 < n_s ? k0 + 1 : k0) * K;
            scalar_t* akd = acc + n_s * K;
            for (int64_t c = 0; c < n_c; ++c) {
              const scalar_t gw = scalar_t(2) * w * inv * gx[c];
              for (int64_t col = 0; col < C; ++col) {
                const int64_t k = c * C + col;
                const scalar_t e = gw * (rho[k] - op[obs * C + col]);  // d d_c / d rho_c
                const scalar_t gd = e * w1[k];
                a0[k] += (scalar_t(1) - t) * gd;
                a1[k] += t * gd;
                akd[k] += e * scalar_t(M_1_PI);
              }
            }
          }
        }
      }
    });
  });
  return partial.sum(0).reshape(B.sizes());
}

}  // namespace den
