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

torch::Tensor zero_table_gradient(const torch::Tensor& B, int64_t blocks) {
  return torch::zeros({blocks, B.size(0) * padded_entries(B.size(1) * B.size(2))}, B.options());
}

torch::Tensor unpad_table_gradient(const torch::Tensor& partial, const torch::Tensor& B) {
  const int64_t K = B.size(1) * B.size(2);
  return partial.sum(0).reshape({B.size(0), padded_entries(K)}).narrow(1, 0, K).reshape(B.sizes());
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

namespace {
/// What the forward's points read and write; C (1 or 3) is a compile-time constant of the bodies.
template <typename scalar_t>
struct RpForwardArgs {
  detail::BasisView<scalar_t> view;
  const scalar_t* z;          // [n_p, n_c]
  const scalar_t* radiance;   // [n_p, m, C]
  scalar_t* out;              // [n_p, m, C]
};

template <typename scalar_t, int64_t kC>
struct RpForwardPoints {
  static DEN_ALWAYS_INLINE void run(const RpForwardArgs<scalar_t>& a, int64_t begin, int64_t end) {
    const auto& view = a.view;
    const int64_t n_c = view.n_c, m = view.m;
    std::vector<scalar_t> rho(view.kp()), w1(view.kp());
    for (int64_t x = begin; x < end; ++x) {
      const scalar_t* zx = a.z + x * n_c;
      for (int64_t j = 0; j < m; ++j) {
        const int64_t obs = x * m + j;
        const scalar_t* r = a.radiance + obs * kC;
        if (!detail::any_light<kC>(r)) continue;  // masked, unlit or back-facing: renders 0
        int64_t k0;
        scalar_t t;
        view.eval(obs, rho.data(), w1.data(), k0, t);
        // sum_c z_c rho_c, the colours side by side (independent sums rather than one chain per colour).
        scalar_t acc[kC] = {};
        for (int64_t c = 0; c < n_c; ++c)
          for (int64_t col = 0; col < kC; ++col) acc[col] += zx[c] * rho[c * kC + col];
        for (int64_t col = 0; col < kC; ++col) a.out[obs * kC + col] = acc[col] * r[col];
      }
    }
  }
};

/// What the backward's blocks read and write.
template <typename scalar_t>
struct RpBackwardArgs {
  detail::BasisView<scalar_t> view;
  const scalar_t* z;         // [n_p, n_c]
  const scalar_t* radiance;  // [n_p, m, C]
  const scalar_t* grad;      // [n_p, m, C]
  scalar_t* dz;              // [n_p, n_c] or null
  scalar_t* partial;         // [blocks, (n_s + 1) kp] or null
  int64_t n_p, per_block;
};

template <typename scalar_t, int64_t kC>
struct RpBackwardBlocks {
  static DEN_ALWAYS_INLINE void run(const RpBackwardArgs<scalar_t>& a, int64_t b_begin, int64_t b_end) {
    const auto& view = a.view;
    const int64_t n_c = view.n_c, m = view.m;
    std::vector<scalar_t> rho(view.kp()), w1(view.kp());
    detail::RpPointGradients<scalar_t, kC> grads(view);
    for (int64_t b = b_begin; b < b_end; ++b) {
      scalar_t* acc = a.partial ? a.partial + b * view.table_entries() : nullptr;
      const int64_t x_end = std::min(a.n_p, (b + 1) * a.per_block);
      for (int64_t x = b * a.per_block; x < x_end; ++x) {
        grads.start(view, a.z + x * n_c);
        for (int64_t j = 0; j < m; ++j) {
          const int64_t obs = x * m + j;
          // dL/d rho for this observation: the upstream gradient times L (i.n) M (W2 of Eq. 12).
          scalar_t g[kC];
          bool any = false;
          for (int64_t col = 0; col < kC; ++col) {
            g[col] = a.grad[obs * kC + col] * a.radiance[obs * kC + col];
            any |= g[col] != scalar_t(0);
          }
          if (!any) continue;
          int64_t k0;
          scalar_t t;
          view.eval(obs, rho.data(), w1.data(), k0, t);
          grads.add(view, g, rho.data(), w1.data(), k0, t, a.dz != nullptr, acc);
        }
        if (a.dz) grads.finish(view, a.dz + x * n_c);
      }
    }
  }
};

}  // namespace

torch::Tensor reprojection_forward(const torch::Tensor& z, const torch::Tensor& B, const torch::Tensor& f0,
                                   const ObservationTerms& terms, const ShadowTables& st,
                                   const torch::Tensor& radiance) {
  check_rp_inputs(z, B, f0, terms, radiance);
  const int64_t n_p = terms.n_p(), m = terms.m(), C = B.size(2);
  auto out = torch::zeros({n_p, m, C}, B.options());
  AT_DISPATCH_FLOATING_TYPES(B.scalar_type(), "reprojection_forward", [&] {
    std::vector<torch::Tensor> keep;
    auto zc = z.contiguous();
    auto rc = radiance.contiguous();
    const RpForwardArgs<scalar_t> args{detail::make_basis_view<scalar_t>(B, f0, terms, st, keep),
                                       zc.data_ptr<scalar_t>(), rc.data_ptr<scalar_t>(), out.data_ptr<scalar_t>()};
    at::parallel_for(0, n_p, 16, [&](int64_t begin, int64_t end) {
      detail::run_for_channels<RpForwardPoints, scalar_t>(C, args, begin, end);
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
  const int64_t n_p = terms.n_p(), C = B.size(2);
  torch::Tensor dz, dB;
  if (!need_z && !need_B) return {dz, dB};
  if (need_z) dz = torch::zeros_like(z);
  const int64_t blocks = detail::reduction_blocks(n_p);
  torch::Tensor partial;  // [blocks, (n_s + 1) kp]
  if (need_B) partial = detail::zero_table_gradient(B, blocks);
  AT_DISPATCH_FLOATING_TYPES(B.scalar_type(), "reprojection_backward", [&] {
    std::vector<torch::Tensor> keep;
    auto zc = z.contiguous();
    auto rc = radiance.contiguous();
    auto gc = grad_out.to(B.scalar_type()).contiguous();
    const RpBackwardArgs<scalar_t> args{detail::make_basis_view<scalar_t>(B, f0, terms, st, keep),
                                        zc.data_ptr<scalar_t>(),
                                        rc.data_ptr<scalar_t>(),
                                        gc.data_ptr<scalar_t>(),
                                        need_z ? dz.data_ptr<scalar_t>() : nullptr,
                                        need_B ? partial.data_ptr<scalar_t>() : nullptr,
                                        n_p,
                                        (n_p + blocks - 1) / blocks};
    at::parallel_for(0, blocks, 1, [&](int64_t b_begin, int64_t b_end) {
      detail::run_for_channels<RpBackwardBlocks, scalar_t>(C, args, b_begin, b_end);
    });
  });
  if (need_B) dB = detail::unpad_table_gradient(partial, B);
  return {dz, dB};
}

}  // namespace den
