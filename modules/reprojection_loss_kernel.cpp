// CPU kernel of RP fused with Eq. 10's squared error: the training step's loss and its Eq. 11 gradients from one
// evaluation of the bases per scored observation, without forming the rendering.
#include <den/util/checks.h>
#include <den/modules/detail/basis_kernel.h>
#include <den/modules/detail/kernels.h>

#include <ATen/Parallel.h>

#include <algorithm>
#include <vector>

namespace den {
namespace {
/// What the fused blocks read and write.
template <typename scalar_t>
struct RpSseArgs {
  detail::BasisView<scalar_t> view;
  const scalar_t* z;         // [n_p, n_c]
  const scalar_t* radiance;  // [n_p, m, C]
  const scalar_t* target;    // [n_p, m, C]
  const bool* counted;       // [n_p, m]: valid and scored
  double* sse;               // [blocks]
  scalar_t* dz;              // [n_p, n_c] or null
  scalar_t* partial;         // [blocks, (n_s + 1) kp] or null
  int64_t n_p, per_block;
};

template <typename scalar_t, int64_t kC>
struct RpSseBlocks {
  static DEN_ALWAYS_INLINE void run(const RpSseArgs<scalar_t>& a, int64_t b_begin, int64_t b_end) {
    const auto& view = a.view;
    const int64_t n_c = view.n_c, m = view.m;
    std::vector<scalar_t> rho(view.kp()), w1(view.kp());
    detail::RpPointGradients<scalar_t, kC> grads(view);
    std::vector<int32_t> kept(m);
    for (int64_t b = b_begin; b < b_end; ++b) {
      scalar_t* acc = a.partial ? a.partial + b * view.table_entries() : nullptr;
      double sse = 0;
      const int64_t x_end = std::min(a.n_p, (b + 1) * a.per_block);
      for (int64_t x = b * a.per_block; x < x_end; ++x) {
        const scalar_t* zx = a.z + x * n_c;
        const bool* cx = a.counted + x * m;
        if (a.dz || acc) grads.start(view, zx);
        const int64_t n = detail::kept_observations(m, kept.data(), [&](int64_t j) { return cx[j]; });
        for (int64_t i = 0; i < n; ++i) {
          const int64_t obs = x * m + kept[i];
          const scalar_t* r = a.radiance + obs * kC;
          const scalar_t* I = a.target + obs * kC;
          if (!detail::any_light<kC>(r)) {  // RP renders 0 here (shadowed or back-facing): the error is the pixel, with no gradient
            for (int64_t col = 0; col < kC; ++col) sse += double(I[col]) * double(I[col]);
            continue;
          }
          int64_t k0;
          scalar_t t;
          view.eval(obs, rho.data(), w1.data(), k0, t);
          // I^ = radiance * sum_c z_c rho_c (Eq. 12), its error, and g = d sse / d(sum_c z_c rho_c).
          scalar_t g[kC] = {};
          for (int64_t c = 0; c < n_c; ++c)
            for (int64_t col = 0; col < kC; ++col) g[col] += zx[c] * rho[c * kC + col];
          for (int64_t col = 0; col < kC; ++col) {
            const scalar_t err = g[col] * r[col] - I[col];
            sse += double(err) * double(err);
            g[col] = scalar_t(2) * err * r[col];
          }
          if (a.dz || acc) grads.add(view, g, rho.data(), w1.data(), k0, t, a.dz != nullptr, acc);
        }
        if (a.dz) grads.finish(view, a.dz + x * n_c);
      }
      a.sse[b] = sse;
    }
  }
};
}  // namespace

ReprojectionSse reprojection_sse(const torch::Tensor& z, const torch::Tensor& B, const torch::Tensor& f0,
                                 const ObservationTerms& terms, const ShadowTables& st, const torch::Tensor& radiance,
                                 const torch::Tensor& target, const torch::Tensor& counted, bool need_z,
                                 bool need_B) {
  const int64_t n_c = check_basis(B, f0, terms.options);
  const int64_t n_p = terms.n_p(), m = terms.m(), C = B.size(2);
  check_shape(z, "z", {n_p, n_c}, "[n_p, n_c] matching the observations and B");
  check_shape(radiance, "radiance", {n_p, m, C}, "[n_p, m, C] matching the terms and B");
  check_shape(target, "target", {n_p, m, C}, "[n_p, m, C] matching the terms and B");
  check_shape(counted, "counted", {n_p, m}, "bool [n_p, m] matching the terms");
  TORCH_CHECK(counted.scalar_type() == torch::kBool, "counted must be bool, got ", counted.scalar_type());
  check_same_dtype(z, "z", B, "B");
  check_same_dtype(radiance, "radiance", B, "B");
  check_same_dtype(target, "target", B, "B");
  const int64_t blocks = detail::reduction_blocks(n_p);
  ReprojectionSse out;
  auto sse = torch::zeros({blocks}, torch::kFloat64);
  if (need_z) out.dz = torch::zeros_like(z);
  torch::Tensor partial;  // [blocks, (n_s + 1) kp]
  if (need_B) partial = detail::zero_table_gradient(B, blocks);
  AT_DISPATCH_FLOATING_TYPES(B.scalar_type(), "reprojection_sse", [&] {
    std::vector<torch::Tensor> keep;
    auto zc = z.contiguous();
    auto rc = radiance.contiguous();
    auto ic = target.contiguous();
    auto cc = counted.contiguous();
    const RpSseArgs<scalar_t> args{detail::make_basis_view<scalar_t>(B, f0, terms, st, keep),
                                   zc.data_ptr<scalar_t>(),
                                   rc.data_ptr<scalar_t>(),
                                   ic.data_ptr<scalar_t>(),
                                   cc.data_ptr<bool>(),
                                   sse.data_ptr<double>(),
                                   need_z ? out.dz.data_ptr<scalar_t>() : nullptr,
                                   need_B ? partial.data_ptr<scalar_t>() : nullptr,
                                   n_p,
                                   (n_p + blocks - 1) / blocks};
    at::parallel_for(0, blocks, 1, [&](int64_t b_begin, int64_t b_end) {
      detail::run_for_channels<RpSseBlocks, scalar_t>(C, args, b_begin, b_end);
    });
  });
  out.sse = sse.sum().to(B.scalar_type());  // the blocks in order: independent of the thread count
  if (need_B) out.dB = detail::unpad_table_gradient(partial, B);
  return out;
}

}  // namespace den
