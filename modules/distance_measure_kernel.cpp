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
/// What the forward's points read and write; C (1 or 3) is a compile-time constant of the bodies.
template <typename scalar_t>
struct DmForwardArgs {
  detail::BasisView<scalar_t> view;
  const scalar_t* rho_obs;    // [n_p, m, C]
  const scalar_t* dm_weight;  // [n_p, m]
  scalar_t* d;                // [n_p, n_c]
};

template <typename scalar_t, int64_t kC>
struct DmForwardPoints {
  static DEN_ALWAYS_INLINE void run(const DmForwardArgs<scalar_t>& a, int64_t begin, int64_t end) {
    const auto& view = a.view;
    const int64_t n_c = view.n_c, m = view.m;
    std::vector<scalar_t> rho(view.kp()), w1(view.kp());
    std::vector<int32_t> kept(m);
    for (int64_t x = begin; x < end; ++x) {
      scalar_t wsum = 0;
      scalar_t* dx = a.d + x * n_c;
      const scalar_t* wx = a.dm_weight + x * m;
      const int64_t n = detail::kept_observations(m, kept.data(), [&](int64_t j) { return wx[j] != scalar_t(0); });
      for (int64_t i = 0; i < n; ++i) {
        const int64_t obs = x * m + kept[i];
        const scalar_t w = wx[kept[i]];
        wsum += w;
        int64_t k0;
        scalar_t t;
        view.eval(obs, rho.data(), w1.data(), k0, t);
        const scalar_t* o = a.rho_obs + obs * kC;
        for (int64_t c = 0; c < n_c; ++c) {
          scalar_t s = 0;
          for (int64_t col = 0; col < kC; ++col) {
            const scalar_t e = rho[c * kC + col] - o[col];
            s += e * e;
          }
          dx[c] += w * s;
        }
      }
      const scalar_t inv = scalar_t(1) / std::max<scalar_t>(wsum, scalar_t(kMinWeightSum));
      for (int64_t c = 0; c < n_c; ++c) dx[c] *= inv;
    }
  }
};

/// What the backward's blocks read and write.
template <typename scalar_t>
struct DmBackwardArgs {
  detail::BasisView<scalar_t> view;
  const scalar_t* rho_obs;    // [n_p, m, C]
  const scalar_t* dm_weight;  // [n_p, m]
  const scalar_t* grad;       // [n_p, n_c]
  scalar_t* partial;          // [blocks, (n_s + 1) kp]
  int64_t n_p, per_block;
};

template <typename scalar_t, int64_t kC>
struct DmBackwardBlocks {
  static DEN_ALWAYS_INLINE void run(const DmBackwardArgs<scalar_t>& a, int64_t b_begin, int64_t b_end) {
    const auto& view = a.view;
    const int64_t n_c = view.n_c, m = view.m;
    std::vector<scalar_t> rho(view.kp()), w1(view.kp()), e(view.kp());  // e: zero in the padding
    std::vector<int32_t> kept(m);
    for (int64_t b = b_begin; b < b_end; ++b) {
      scalar_t* acc = a.partial + b * view.table_entries();
      const int64_t x_end = std::min(a.n_p, (b + 1) * a.per_block);
      for (int64_t x = b * a.per_block; x < x_end; ++x) {
        const scalar_t* wx = a.dm_weight + x * m;
        scalar_t wsum = 0;
        for (int64_t j = 0; j < m; ++j) wsum += wx[j];
        if (wsum == scalar_t(0)) continue;
        const scalar_t inv = scalar_t(1) / std::max<scalar_t>(wsum, scalar_t(kMinWeightSum));
        const scalar_t* gx = a.grad + x * n_c;
        const int64_t n = detail::kept_observations(m, kept.data(), [&](int64_t j) { return wx[j] != scalar_t(0); });
        for (int64_t i = 0; i < n; ++i) {
          const int64_t obs = x * m + kept[i];
          const scalar_t w = wx[kept[i]];
          int64_t k0;
          scalar_t t;
          view.eval(obs, rho.data(), w1.data(), k0, t);
          const scalar_t* o = a.rho_obs + obs * kC;
          for (int64_t c = 0; c < n_c; ++c) {
            const scalar_t gw = scalar_t(2) * w * inv * gx[c];
            for (int64_t col = 0; col < kC; ++col)
              e[c * kC + col] = gw * (rho[c * kC + col] - o[col]);  // d d_c / d rho_c
          }
          detail::scatter_basis_gradient(acc, view, k0, t, e.data(), w1.data());
        }
      }
    }
  }
};
}  // namespace

torch::Tensor distance_measure_forward(const torch::Tensor& B, const torch::Tensor& f0, const ObservationTerms& terms,
                                       const ShadowTables& st, const torch::Tensor& rho_obs,
                                       const torch::Tensor& dm_weight) {
  check_dm_inputs(B, f0, terms, rho_obs, dm_weight);
  const int64_t n_p = terms.n_p(), C = B.size(2), n_c = B.size(1);
  auto out = torch::zeros({n_p, n_c}, B.options());
  AT_DISPATCH_FLOATING_TYPES(B.scalar_type(), "distance_measure_forward", [&] {
    std::vector<torch::Tensor> keep;
    auto oc = rho_obs.contiguous();
    auto wc = dm_weight.contiguous();
    const DmForwardArgs<scalar_t> args{detail::make_basis_view<scalar_t>(B, f0, terms, st, keep),
                                       oc.data_ptr<scalar_t>(), wc.data_ptr<scalar_t>(), out.data_ptr<scalar_t>()};
    at::parallel_for(0, n_p, 16, [&](int64_t begin, int64_t end) {
      detail::run_for_channels<DmForwardPoints, scalar_t>(C, args, begin, end);
    });
  });
  return out;
}

torch::Tensor distance_measure_backward(const torch::Tensor& grad_out, const torch::Tensor& B,
                                        const torch::Tensor& f0, const ObservationTerms& terms,
                                        const ShadowTables& st, const torch::Tensor& rho_obs,
                                        const torch::Tensor& dm_weight) {
  check_dm_inputs(B, f0, terms, rho_obs, dm_weight);
  const int64_t n_p = terms.n_p(), C = B.size(2), n_c = B.size(1);
  check_shape(grad_out, "grad_out", {n_p, n_c}, "[n_p, n_c] like the layer's output");
  const int64_t blocks = detail::reduction_blocks(n_p);
  auto partial = detail::zero_table_gradient(B, blocks);
  AT_DISPATCH_FLOATING_TYPES(B.scalar_type(), "distance_measure_backward", [&] {
    std::vector<torch::Tensor> keep;
    auto oc = rho_obs.contiguous();
    auto wc = dm_weight.contiguous();
    auto gc = grad_out.to(B.scalar_type()).contiguous();
    const DmBackwardArgs<scalar_t> args{detail::make_basis_view<scalar_t>(B, f0, terms, st, keep),
                                        oc.data_ptr<scalar_t>(),
                                        wc.data_ptr<scalar_t>(),
                                        gc.data_ptr<scalar_t>(),
                                        partial.data_ptr<scalar_t>(),
                                        n_p,
                                        (n_p + blocks - 1) / blocks};
    at::parallel_for(0, blocks, 1, [&](int64_t b_begin, int64_t b_end) {
      detail::run_for_channels<DmBackwardBlocks, scalar_t>(C, args, b_begin, b_end);
    });
  });
  return detail::unpad_table_gradient(partial, B);
}

}  // namespace den
