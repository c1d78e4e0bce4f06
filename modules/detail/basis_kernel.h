#pragma once
// The per-observation evaluation shared by the RP and DM kernels: every basis and colour of B* at one
// observation, in the stable form of DESIGN.md 3, with S and F held fixed (Eq. 11). Internal to modules/.
#include <den/brdf/microfacet.h>
#include <den/modules/detail/kernel_isa.h>

#include <cmath>
#include <cstdint>

namespace den {
namespace detail {

/// Pointers into contiguous tensors; one instance per kernel call.
template <typename scalar_t>
struct BasisView {
  int64_t n_s, n_t, n_c, C, m;
  const scalar_t* B;        // [n_s + 1, n_c, C]
  const scalar_t* ks;       // [n_c, C]        (shadowing)
  const scalar_t* lambda;   // [n_t, n_c, C]   (shadowing)
  const scalar_t* f0;       // [n_c]           (Fresnel)
  const int64_t* h_index;   // [n_p, m]
  const scalar_t* h_weight;
  const int64_t* i_index;   // (shadowing)
  const scalar_t* i_weight;
  const int64_t* o_index;   // (shadowing, not co-located)
  const scalar_t* o_weight;
  const scalar_t* schlick;  // (Fresnel, not co-located)
  const scalar_t* inv_cos;  // (no shadowing)

  int64_t nc3() const { return n_c * C; }

  /// Basis values rho[c * C + col] and the factor w1[c * C + col] that multiplies the interpolated NDF value,
  /// at observation `obs` (= x * m + j). Also returns the NDF lookup through k0 and t.
  DEN_ALWAYS_INLINE void eval(int64_t obs, scalar_t* rho, scalar_t* w1, int64_t& k0, scalar_t& t) const {
    const int64_t K = nc3();
    k0 = h_index[obs];
    t = h_weight[obs];
    const scalar_t* D0 = B + k0 * K;
    // weight 0 at the last sample: index k0 + 1 is never needed there, so read k0 again (stays in bounds).
    const scalar_t* D1 = B + (t > scalar_t(0) ? k0 + 1 : k0) * K;
    const scalar_t* kd = B + n_s * K;
    // Geometry factor per (c, col): k_s^2 / (4 Lambda(i) Lambda(o)), or 1 / (4 (i.n)(o.n)) without shadowing.
    if (lambda != nullptr) {
      const int64_t ii = i_index[obs];
      const scalar_t iw = i_weight[obs];
      const scalar_t* Li0 = lambda + ii * K;
      const scalar_t* Li1 = lambda + (iw > scalar_t(0) ? ii + 1 : ii) * K;
      if (o_index != nullptr) {
        const int64_t oi = o_index[obs];
        const scalar_t ow = o_weight[obs];
        const scalar_t* Lo0 = lambda + oi * K;
        const scalar_t* Lo1 = lambda + (ow > scalar_t(0) ? oi + 1 : oi) * K;
        for (int64_t k = 0; k < K; ++k) {
          const scalar_t lam_i = Li0[k] + iw * (Li1[k] - Li0[k]);
          const scalar_t lam_o = Lo0[k] + ow * (Lo1[k] - Lo0[k]);
          w1[k] = scalar_t(0.25) * ks[k] * ks[k] / (lam_i * lam_o);
        }
      } else {
        for (int64_t k = 0; k < K; ++k) {
          const scalar_t r = ks[k] / (Li0[k] + iw * (Li1[k] - Li0[k]));
          w1[k] = scalar_t(0.25) * r * r;
        }
      }
    } else {
      const scalar_t g = inv_cos[obs];
      for (int64_t k = 0; k < K; ++k) w1[k] = g;
    }
    if (schlick != nullptr) {
      const scalar_t s = schlick[obs];
      for (int64_t c = 0; c < n_c; ++c) {
        const scalar_t F = f0[c] + (scalar_t(1) - f0[c]) * s;
        for (int64_t col = 0; col < C; ++col) w1[c * C + col] *= F;
      }
    }
    constexpr scalar_t kInvPi = scalar_t(M_1_PI);
    for (int64_t k = 0; k < K; ++k) rho[k] = kd[k] * kInvPi + (D0[k] + t * (D1[k] - D0[k])) * w1[k];
  }
};

/// The k loop of scatter_basis_gradient where the two NDF samples are distinct rows (restrict: vectorised).
template <typename scalar_t>
DEN_ALWAYS_INLINE void scatter_two_rows(scalar_t* __restrict a0, scalar_t* __restrict a1, scalar_t* __restrict akd,
                                        const scalar_t* __restrict e, const scalar_t* __restrict w1, scalar_t t,
                                        int64_t K) {
  constexpr scalar_t kInvPi = scalar_t(M_1_PI);
  for (int64_t k = 0; k < K; ++k) {
    const scalar_t gd = e[k] * w1[k];
    a0[k] += (scalar_t(1) - t) * gd;
    a1[k] += t * gd;
    akd[k] += e[k] * kInvPi;
  }
}

/// Eq. 11 for the table, one observation: its dL/d rho (e[k], k = c C + col) into a block's gradient buffer acc
/// [(n_s + 1) K]: e W1 into the two interpolated NDF samples (weights 1 - t and t), e / pi into k_d.
template <typename scalar_t>
DEN_ALWAYS_INLINE void scatter_basis_gradient(scalar_t* acc, int64_t K, int64_t n_s, int64_t k0, scalar_t t,
                                              const scalar_t* e, const scalar_t* w1) {
  scalar_t* akd = acc + n_s * K;
  scalar_t* a0 = acc + k0 * K;
  if (k0 + 1 < n_s) return scatter_two_rows(a0, a0 + K, akd, e, w1, t, K);
  // The last sample: its weight t is 0 (ndf_table.h; eval reads no row beyond it), so all of e W1 lands on it.
  for (int64_t k = 0; k < K; ++k) a0[k] += e[k] * w1[k], akd[k] += e[k] * scalar_t(M_1_PI);
}

/// Body<scalar_t, C> for the channel count of `C` (1 or 3, as check_basis allows).
template <template <typename, int64_t> class Body, typename scalar_t, typename Args>
void run_for_channels(int64_t C, const Args& args, int64_t begin, int64_t end) {
  if (C == 3) return run_kernel<Body<scalar_t, 3>>(args, begin, end);
  TORCH_CHECK(C == 1, "the layers' kernels take 1 or 3 colour channels, not ", C);
  run_kernel<Body<scalar_t, 1>>(args, begin, end);
}

/// Build the view from the terms and the (detached) shadow tables; all tensors converted to scalar_t and made
/// contiguous into `keep`, which must outlive the view.
template <typename scalar_t>
BasisView<scalar_t> make_basis_view(const torch::Tensor& B, const torch::Tensor& f0, const ObservationTerms& terms,
                                    const ShadowTables& st, std::vector<torch::Tensor>& keep) {
  const auto dtype = B.scalar_type();
  auto hold = [&](const torch::Tensor& t, torch::ScalarType type) -> const void* {
    if (!t.defined()) return nullptr;
    keep.push_back(t.to(type).contiguous());
    return keep.back().data_ptr();
  };
  // The lookups index tables of the terms' sizes: the tables handed in must be of those sizes.
  TORCH_CHECK(B.size(0) == terms.options.n_s() + 1, "B has ", B.size(0), " rows; the observation terms index n_s + 1 = ",
              terms.options.n_s() + 1);
  TORCH_CHECK(!terms.options.shadowing() || (st.lambda.defined() && st.lambda.size(0) == terms.options.n_t()),
              "the shadow tables have ", st.lambda.defined() ? st.lambda.size(0) : 0,
              " nodes; the observation terms index n_t = ", terms.options.n_t());
  BasisView<scalar_t> v{};
  v.n_s = terms.options.n_s();
  v.n_t = terms.options.n_t();
  v.n_c = B.size(1);
  v.C = B.size(2);
  v.m = terms.m();
  v.B = static_cast<const scalar_t*>(hold(B, dtype));
  v.ks = static_cast<const scalar_t*>(hold(st.ks, dtype));
  v.lambda = static_cast<const scalar_t*>(hold(st.lambda, dtype));
  v.f0 = static_cast<const scalar_t*>(hold(f0, dtype));
  v.h_index = static_cast<const int64_t*>(hold(terms.h.index, torch::kInt64));
  v.h_weight = static_cast<const scalar_t*>(hold(terms.h.weight, dtype));
  v.i_index = static_cast<const int64_t*>(hold(terms.i.index, torch::kInt64));
  v.i_weight = static_cast<const scalar_t*>(hold(terms.i.weight, dtype));
  v.o_index = static_cast<const int64_t*>(hold(terms.o.index, torch::kInt64));
  v.o_weight = static_cast<const scalar_t*>(hold(terms.o.weight, dtype));
  v.schlick = static_cast<const scalar_t*>(hold(terms.schlick, dtype));
  v.inv_cos = static_cast<const scalar_t*>(hold(terms.inv_cos, dtype));
  return v;
}

/// Gradient accumulation for B* without races and independent of the thread count: the points are split into
/// a fixed number of contiguous blocks (a function of n_p only), each block sums into its own buffer, and the
/// buffers are added in block order.
int64_t reduction_blocks(int64_t n_p);

}  // namespace detail
}  // namespace den
