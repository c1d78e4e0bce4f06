// CPU kernels of the Re-Projection layer (Eq. 10-12).
#include <den/util/checks.h>
#include <den/modules/detail/basis_kernel.h>
#include <den/modules/detail/kernels.h>

#include <ATen/Parallel.h>

#include <algorithm>
#include <vector>

namespace den {
namespace detail {
int64_t reduction_blocks(int64_t n_p) {
  // Up to 64 blocks of at least 16 points: enough for any core count here, few enough that the per-block
  // buffers ((n_s + 1) n_c C values each) stay small.
  return std::max<int64_t>(1, std::min<int64_t>(64, (n_p + 15) / 16));
}
}  // namespace detail

namespace {
void check_rp_inputs(const torch::Tensor& z, const torch::Tensor& B, const torch::Tensor& f0,
                     const ObservationTerms& terms, const torch::Tensor& radiance) {
  const int64_t n_c = check_basis(B, f0, terms.options);
  check_shape(z, "z", {terms.n_p(), n_c}, "[n_p, n_c] matching the observations and B");
  check_shape(radiance, "radiance", {terms.n_p(), terms.m(), B.size(2)}, "[n_p, m, C] matching the terms and B");
  check_same_dtype(z, "z", B, "B");
  check_same_dtype(radiance, "radiance", B, "B");
}
}  // namespace

torch::Tensor reprojection_forward(const torch::Tensor& z, const torch::Tensor& B, const torch::Tensor& f0,
                                   const ObservationTerms& terms, const ShadowTables& st,
                                   const torch::Tensor& radiance) {
  check_rp_inputs(z, B, f0, terms, radiance);
  const int64_t n_p = terms.n_p(), m = terms.m(), C = B.size(2);
  auto out = torch::zeros({n_p, m, C}, B.options());
  AT_DISPATCH_FLOATING_TYPES(B.scalar_type(), "reprojection_forward", [&] {
    std::vector<torch::Tensor> keep;
    auto view = detail::make_basis_view<scalar_t>(B, f0, terms, st, keep);
    auto zc = z.contiguous();
    auto rc = radiance.contiguous();
    const scalar_t* zp = zc.data_ptr<scalar_t>();
    const scalar_t* rp = rc.data_ptr<scalar_t>();
    scalar_t* op = out.data_ptr<scalar_t>();
    const int64_t n_c = view.n_c, K = view.nc3();
    at::parallel_for(0, n_p, 16, [&](int64_t begin, int64_t end) {
      std::vector<scalar_t> rho(K), w1(K);
      for (int64_t x = begin; x < end; ++x) {
        const scalar_t* zx = zp + x * n_c;
        for (int64_t j = 0; j < m; ++j) {
          const int64_t obs = x * m + j;
          const scalar_t* r = rp + obs * C;
          bool lit = false;
          for (int64_t col = 0; col < C; ++col) lit |= r[col] != scalar_t(0);
          if (!lit) continue;  // masked, unlit or back-facing: renders 0 and needs no basis values
          int64_t k0;
          scalar_t t;
          view.eval(obs, rho.data(), w1.data(), k0, t);
          for (int64_t col = 0; col < C; ++col) {
            scalar_t acc = 0;
            for (int64_t c = 0; c < n_c; ++c) acc += zx[c] * rho[c * C + col];
            op[obs * C + col] = acc * r[col];
          }
        }
      }
    });
  });
  return out;
}

std::pair<torch::Tensor, torch::Tensor> reprojection_backward(const torch::Tensor& grad_out, const torch::Tensor& z,
                                                              const torch::Tensor& B, const torch::Tensor& f0,
                                                              const ObservationTerms& terms, const ShadowTables& st,
                                                              const torch::Tensor& radiance, bool need_z,
                                                              bool need_B) {
  check_rp_inputs(z, B, f0, terms, radiance);
  check_shape(grad_out, "grad_out", {terms.n_p(), terms.m(), B.size(2)}, "[n_p, m, C] like the layer's output");
  const int64_t n_p = terms.n_p(), m = terms.m(), C = B.size(2);
  torch::Tensor dz, dB;
  if (!need_z && !need_B) return {dz, dB};
  if (need_z) dz = torch::zeros_like(z);
  const int64_t blocks = detail::reduction_blocks(n_p);
  const int64_t B_size = B.numel();
  torch::Tensor partial;  // [blocks, (n_s + 1) n_c C]
  if (need_B) partial = torch::zeros({blocks, B_size}, B.options());
  AT_DISPATCH_FLOATING_TYPES(B.scalar_type(), "reprojection_backward", [&] {
    std::vector<torch::Tensor> keep;
    auto view = detail::make_basis_view<scalar_t>(B, f0, terms, st, keep);
    auto zc = z.contiguous();
    auto rc = radiance.contiguous();
    auto gc = grad_out.to(B.scalar_type()).contiguous();
    const scalar_t* zp = zc.data_ptr<scalar_t>();
    const scalar_t* rp = rc.data_ptr<scalar_t>();
    const scalar_t* gp = gc.data_ptr<scalar_t>();
    scalar_t* dzp = need_z ? dz.data_ptr<scalar_t>() : nullptr;
    scalar_t* pp = need_B ? partial.data_ptr<scalar_t>() : nullptr;
    const int64_t n_c = view.n_c, K = view.nc3(), n_s = view.n_s;
    const int64_t per_block = (n_p + blocks - 1) / blocks;
    at::parallel_for(0, blocks, 1, [&](int64_t b_begin, int64_t b_end) {
      std::vector<scalar_t> rho(K), w1(K), g(C);
      for (int64_t b = b_begin; b < b_end; ++b) {
        scalar_t* acc = pp ? pp + b * B_size : nullptr;
        const int64_t x_end = std::min(n_p, (b + 1) * per_block);
        for (int64_t x = b * per_block; x < x_end; ++x) {
          const scalar_t* zx = zp + x * n_c;
          for (int64_t j = 0; j < m; ++j) {
            const int64_t obs = x * m + j;
            // dL/d rho for this observation: the upstream gradient times L (i.n) M (W2 of Eq. 12).
            bool any = false;
            for (int64_t col = 0; col < C; ++col) {
              g[col] = gp[obs * C + col] * rp[obs * C + col];
              any |= g[col] != scalar_t(0);
            }
            if (!any) continue;
            int64_t k0;
            scalar_t t;
            view.eval(obs, rho.data(), w1.data(), k0, t);
            if (dzp) {
              for (int64_t c = 0; c < n_c; ++c) {
                scalar_t s = 0;
                for (int64_t col = 0; col < C; ++col) s += g[col] * rho[c * C + col];
                dzp[x * n_c + c] += s;
              }
            }
            if (acc) {
              // Eq. 11 for the table: z_c W1 W2 scattered into the two interpolated samples; k_d gets z_c W2 / pi.
              scalar_t* a0 = acc + k0 * K;
              scalar_t* a1 = acc + (k0 + 1 < n_s ? k0 + 1 : k0) * K;
              scalar_t* akd = acc + n_s * K;
              for (int64_t c = 0; c < n_c; ++c) {
                for (int64_t col = 0; col < C; ++col) {
                  const int64_t k = c * C + col;
                  const scalar_t a = g[col] * zx[c];
                  const scalar_t gd = a * w1[k];
                  a0[k] += (scalar_t(1) - t) * gd;
                  a1[k] += t * gd;
                  akd[k] += a * scalar_t(M_1_PI);
                }
              }
            }
          }
        }
      }
    });
  });
  if (need_B) dB = partial.sum(0).reshape(B.sizes());
  return {dz, dB};
}

}  // namespace den
