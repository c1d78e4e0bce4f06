#pragma once
// The per-observation evaluation shared by the RP and DM kernels: every basis and colour of B* at one
// observation, in the stable form of docs/design.md 3, with S and F held fixed (Eq. 11). Internal to modules/.
#include <den/brdf/fresnel.h>
#include <den/brdf/microfacet.h>
#include <den/modules/detail/kernel_isa.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

namespace den {
namespace detail {

/// Lanes the flat (basis, colour) loops run in: each table row is padded to a multiple of 8 entries, so that
/// every loop over them is whole AVX vectors of float (two of double), with no remainder loop.
constexpr int64_t kBasisLanes = 8;
/// n_c C entries padded to a whole number of lanes.
inline int64_t padded_entries(int64_t nc3) { return (nc3 + kBasisLanes - 1) / kBasisLanes * kBasisLanes; }

/// Pointers into contiguous tensors; one instance per kernel call. The tables are copies with their n_c C
/// entries (k = c C + col) padded to a row stride of kp() = blocks * kBasisLanes: B* and k_s with zeros, Lambda
/// with ones, so that a padded entry evaluates to rho = 0 and w1 = 0 (or 1 / (4 (i.n)(o.n)) without shadowing,
/// still with rho = 0). Consumers read entries k < nc3() only.
template <typename scalar_t>
struct BasisView {
  int64_t n_s, n_t, n_c, C, m;
  int64_t blocks;           // kp() / kBasisLanes
  const scalar_t* B;        // [n_s + 1, kp]
  const scalar_t* ks;       // [kp]            (shadowing)
  const scalar_t* lambda;   // [n_t, kp]       (shadowing)
  const scalar_t* f0;       // [kp]: F0 of each entry's basis (Fresnel)
  const int64_t* h_index;   // [n_p, m]
  const scalar_t* h_weight;
  const int64_t* i_index;   // (shadowing)
  const scalar_t* i_weight;
  const int64_t* o_index;   // (shadowing, not co-located)
  const scalar_t* o_weight;
  const scalar_t* schlick;  // (Fresnel, not co-located)
  const scalar_t* inv_cos;  // (no shadowing)

  int64_t nc3() const { return n_c * C; }
  /// The padded row stride, a multiple of kBasisLanes (written so that the compiler can tell).
  int64_t kp() const { return blocks * kBasisLanes; }
  /// Entries of one block's table-gradient buffer: (n_s + 1) rows of kp().
  int64_t table_entries() const { return (n_s + 1) * kp(); }

  /// Basis values rho[c * C + col] and the factor w1[c * C + col] that multiplies the interpolated NDF value,
  /// at observation `obs` (= x * m + j), for all kp() entries. Also returns the NDF lookup through k0 and t.
  DEN_ALWAYS_INLINE void eval(int64_t obs, scalar_t* __restrict rho, scalar_t* __restrict w1, int64_t& k0,
                              scalar_t& t) const {
    const int64_t Kp = kp();
    k0 = h_index[obs];
    t = h_weight[obs];
    const scalar_t* D0 = B + k0 * Kp;
    // weight 0 at the last sample: index k0 + 1 is never needed there, so read k0 again (stays in bounds).
    const scalar_t* D1 = B + (t > scalar_t(0) ? k0 + 1 : k0) * Kp;
    const scalar_t* kd = B + n_s * Kp;
    // Geometry factor per (c, col): k_s^2 / (4 Lambda(i) Lambda(o)), or 1 / (4 (i.n)(o.n)) without shadowing;
    // then times the Fresnel factor, and the basis value from it. One loop over the entries per case (each
    // entry's operations in the same order as three loops would do them: the same values), so that W1 is
    // stored once and not read back.
    const Rows r{blocks, D0, D1, kd, t, rho, w1};
    if (lambda != nullptr) {
      const int64_t ii = i_index[obs];
      const scalar_t iw = i_weight[obs];
      const scalar_t* Li0 = lambda + ii * Kp;
      const scalar_t* Li1 = lambda + (iw > scalar_t(0) ? ii + 1 : ii) * Kp;
      if (o_index != nullptr) {
        const int64_t oi = o_index[obs];
        const scalar_t ow = o_weight[obs];
        const scalar_t* Lo0 = lambda + oi * Kp;
        const scalar_t* Lo1 = lambda + (ow > scalar_t(0) ? oi + 1 : oi) * Kp;
        return fresnel_rows(r, obs, [=](int64_t k) DEN_ALWAYS_INLINE_LAMBDA {
          const scalar_t lam_i = Li0[k] + iw * (Li1[k] - Li0[k]);
          const scalar_t lam_o = Lo0[k] + ow * (Lo1[k] - Lo0[k]);
          return scalar_t(0.25) * ks[k] * ks[k] / (lam_i * lam_o);
        });
      }
      return fresnel_rows(r, obs, [=](int64_t k) DEN_ALWAYS_INLINE_LAMBDA {
        const scalar_t q = ks[k] / (Li0[k] + iw * (Li1[k] - Li0[k]));
        return scalar_t(0.25) * q * q;
      });
    }
    const scalar_t g = inv_cos[obs];
    fresnel_rows(r, obs, [=](int64_t) DEN_ALWAYS_INLINE_LAMBDA { return g; });
  }

 private:
  /// What the entry loop writes and the NDF rows it reads.
  struct Rows {
    int64_t blocks;  // the entries are blocks * kBasisLanes (a multiple the compiler can see)
    const scalar_t* D0;
    const scalar_t* D1;
    const scalar_t* kd;
    scalar_t t;
    scalar_t* rho;
    scalar_t* w1;
  };
  /// The entry loop: w1 = geometry(k), times the Schlick factor where Fresnel is on, and rho from it.
  template <typename Geometry>
  DEN_ALWAYS_INLINE void fresnel_rows(const Rows& r, int64_t obs, const Geometry& geometry) const {
    if (schlick != nullptr) {
      const scalar_t s = schlick[obs];
      return entry_loop(r, [&](int64_t k) DEN_ALWAYS_INLINE_LAMBDA {
        scalar_t w = geometry(k);
        w *= schlick_fresnel(f0[k], s);
        return w;
      });
    }
    entry_loop(r, geometry);
  }
  template <typename Factor>
  static DEN_ALWAYS_INLINE void entry_loop(const Rows& r, const Factor& factor) {
    constexpr scalar_t kInvPi = scalar_t(M_1_PI);
    const scalar_t* __restrict D0 = r.D0;
    const scalar_t* __restrict D1 = r.D1;
    const scalar_t* __restrict kd = r.kd;
    scalar_t* __restrict rho = r.rho;
    scalar_t* __restrict w1 = r.w1;
    const scalar_t t = r.t;
    for (int64_t k = 0; k < r.blocks * kBasisLanes; ++k) {
      const scalar_t w = factor(k);
      w1[k] = w;
      rho[k] = kd[k] * kInvPi + (D0[k] + t * (D1[k] - D0[k])) * w;
    }
  }
};

/// The indices j < m of a point's observations that `keep(j)` is true for, in order, into `out` (m entries);
/// returns how many. Branch-free: the light hold-out keeps a random half of a point's observations, and a
/// branch on each costs a misprediction for every other observation.
template <typename Keep>
DEN_ALWAYS_INLINE int64_t kept_observations(int64_t m, int32_t* __restrict out, const Keep& keep) {
  int64_t n = 0;
  for (int64_t j = 0; j < m; ++j) {
    out[n] = static_cast<int32_t>(j);
    n += keep(j) ? 1 : 0;
  }
  return n;
}

/// True if any channel of an observation's radiance r[kC] is non-zero: a masked, unlit or back-facing
/// observation (all zero) renders 0 and needs no basis values.
template <int64_t kC, typename scalar_t>
DEN_ALWAYS_INLINE bool any_light(const scalar_t* r) {
  bool lit = false;
  for (int64_t col = 0; col < kC; ++col) lit |= r[col] != scalar_t(0);
  return lit;
}

/// The k loop of scatter_basis_gradient where the two NDF samples are distinct rows (restrict: vectorised).
template <typename scalar_t>
DEN_ALWAYS_INLINE void scatter_two_rows(scalar_t* __restrict a0, scalar_t* __restrict a1, scalar_t* __restrict akd,
                                        const scalar_t* __restrict e, const scalar_t* __restrict w1, scalar_t t,
                                        int64_t blocks) {
  constexpr scalar_t kInvPi = scalar_t(M_1_PI);
  for (int64_t k = 0; k < blocks * kBasisLanes; ++k) {
    const scalar_t gd = e[k] * w1[k];
    a0[k] += (scalar_t(1) - t) * gd;
    a1[k] += t * gd;
    akd[k] += e[k] * kInvPi;
  }
}

/// Eq. 11 for the table, one observation: its dL/d rho (e[k], k = c C + col, zero in the padding) into a
/// block's gradient buffer acc [(n_s + 1) kp] (the view's padded layout): e W1 into the two interpolated NDF
/// samples (weights 1 - t and t), e / pi into k_d.
template <typename scalar_t>
DEN_ALWAYS_INLINE void scatter_basis_gradient(scalar_t* acc, const BasisView<scalar_t>& view, int64_t k0,
                                              scalar_t t, const scalar_t* e, const scalar_t* w1) {
  const int64_t Kp = view.kp();
  scalar_t* akd = acc + view.n_s * Kp;
  scalar_t* a0 = acc + k0 * Kp;
  if (k0 + 1 < view.n_s) return scatter_two_rows(a0, a0 + Kp, akd, e, w1, t, view.blocks);
  // The last sample: its weight t is 0 (ndf_table.h; eval reads no row beyond it), so all of e W1 lands on it.
  for (int64_t k = 0; k < Kp; ++k) a0[k] += e[k] * w1[k], akd[k] += e[k] * scalar_t(M_1_PI);
}

/// RP's gradients over one point's observations, in whole vectors of entries k = c C + col: dz_c = sum over
/// observations and colours of g_col rho_c,col (W2 of Eq. 12 in g), and Eq. 11 for the table, z_c g_col W1 into
/// the two interpolated NDF samples and z_c g_col / pi into k_d. Per observation, g_col is spread over the
/// entries of its colour by 0/1 masks (gk = sum_col g_col colour[col][k], exact: the other colours' terms are g
/// times 0), dz's terms gk rho_k are summed per entry, and each entry's sums are added over its colours once at
/// the end of the point: vector operations per lane block where the per-basis sums were scalar. Scratch of
/// kp() entries each, built once per kernel call.
template <typename scalar_t, int64_t kC>
struct RpPointGradients {
  std::vector<scalar_t> colour;  // [kC, kp]: 1 where entry k is of colour col, 0 elsewhere and in the padding
  std::vector<scalar_t> zk;      // [kp]: z_c of entry k's basis, 0 in the padding
  std::vector<scalar_t> dz_k;    // [kp]: the point's dz terms summed per entry
  std::vector<scalar_t> e;       // [kp]: dL/d rho of one observation, z_c g_col (0 in the padding)

  explicit RpPointGradients(const BasisView<scalar_t>& view)
      : colour(kC * view.kp()), zk(view.kp()), dz_k(view.kp()), e(view.kp()) {
    for (int64_t k = 0; k < view.nc3(); ++k) colour[(k % kC) * view.kp() + k] = scalar_t(1);
  }
  /// Start point x of weights zx [n_c].
  void start(const BasisView<scalar_t>& view, const scalar_t* zx) {
    for (int64_t k = 0; k < view.nc3(); ++k) zk[k] = zx[k / kC];
    std::fill(dz_k.begin(), dz_k.end(), scalar_t(0));
  }
  /// One observation's gradients from g[col] and its basis values; acc: the block's table gradient, or null.
  DEN_ALWAYS_INLINE void add(const BasisView<scalar_t>& view, const scalar_t (&g)[kC], const scalar_t* rho,
                             const scalar_t* w1, int64_t k0, scalar_t t, bool need_dz, scalar_t* acc) {
    const int64_t blocks = view.blocks, Kp = view.kp();
    if (acc) {
      if (need_dz)
        spread<true, true>(blocks, Kp, g, colour.data(), zk.data(), rho, dz_k.data(), e.data());
      else
        spread<false, true>(blocks, Kp, g, colour.data(), zk.data(), rho, dz_k.data(), e.data());
      scatter_basis_gradient(acc, view, k0, t, e.data(), w1);
    } else if (need_dz) {
      spread<true, false>(blocks, Kp, g, colour.data(), zk.data(), rho, dz_k.data(), e.data());
    }
  }
  /// End the point: dz_c += the sum of its entries' sums over the colours (into dz [n_c]).
  void finish(const BasisView<scalar_t>& view, scalar_t* dz) const {
    for (int64_t c = 0; c < view.n_c; ++c) {
      scalar_t s = 0;
      for (int64_t col = 0; col < kC; ++col) s += dz_k[c * kC + col];
      dz[c] += s;
    }
  }

 private:
  /// gk, then dz's terms gk rho_k and e_k = gk z_k (restrict parameters: GCC vectorises this loop only so).
  template <bool kNeedDz, bool kNeedE>
  static DEN_ALWAYS_INLINE void spread(int64_t blocks, int64_t Kp, const scalar_t (&g)[kC],
                                       const scalar_t* __restrict col, const scalar_t* __restrict z,
                                       const scalar_t* __restrict rho, scalar_t* __restrict dz,
                                       scalar_t* __restrict e) {
    for (int64_t k = 0; k < blocks * kBasisLanes; ++k) {
      scalar_t gk = g[0] * col[k];
      for (int64_t c = 1; c < kC; ++c) gk += g[c] * col[c * Kp + k];
      if (kNeedDz) dz[k] += gk * rho[k];
      if (kNeedE) e[k] = gk * z[k];
    }
  }
};

/// Zeroed table-gradient buffers of a backward's blocks, [blocks, (n_s + 1) kp], in B's dtype.
torch::Tensor zero_table_gradient(const torch::Tensor& B, int64_t blocks);

/// The table gradient [blocks, (n_s + 1) kp] of a backward's blocks, summed in block order and unpadded to B's
/// shape [n_s + 1, n_c, C].
torch::Tensor unpad_table_gradient(const torch::Tensor& partial, const torch::Tensor& B);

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
  v.blocks = padded_entries(v.nc3()) / kBasisLanes;
  // The tables as rows of n_c C entries, padded to kp with `fill`.
  auto padded = [&](const torch::Tensor& t, double fill) -> const scalar_t* {
    if (!t.defined()) return nullptr;
    auto rows = t.to(dtype).reshape({-1, v.nc3()});
    keep.push_back(torch::constant_pad_nd(rows, {0, v.kp() - v.nc3()}, fill).contiguous());
    return keep.back().data_ptr<scalar_t>();
  };
  v.B = padded(B, 0.0);
  v.ks = padded(st.ks, 0.0);
  v.lambda = padded(st.lambda, 1.0);
  v.f0 = f0.defined() ? padded(f0.to(dtype).unsqueeze(1).expand({v.n_c, v.C}), 0.0) : nullptr;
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
