#include <den/data/observation_values.h>

#include <den/util/checks.h>

#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <mutex>

namespace den {

void validate_layout(const Observations& obs, const std::string& source) {
  const std::string s = source + ": ";
  TORCH_CHECK(obs.I.defined() && obs.I.dim() == 3 && (obs.I.size(2) == 1 || obs.I.size(2) == 3), s, "I has shape ",
              obs.I.defined() ? shape_string(obs.I) : std::string("(undefined)"), "; expected [n_p, m, C] with C = 1 or 3");
  TORCH_CHECK(obs.I.scalar_type() == torch::kFloat32 || obs.I.scalar_type() == torch::kFloat64, s,
              "I must be float32 or float64, got ", obs.I.scalar_type());
  const int64_t n_p = obs.I.size(0), m = obs.I.size(1);
  TORCH_CHECK(obs.P.defined(), s, "P is undefined");
  TORCH_CHECK(obs.L.defined(), s, "L is undefined");
  check_same_dtype(obs.I, (s + "I").c_str(), obs.P, "P");
  check_same_dtype(obs.I, (s + "I").c_str(), obs.L, "L");
  TORCH_CHECK(obs.P.dim() == 3 && obs.P.size(0) == n_p && obs.P.size(1) == m &&
                  (obs.P.size(2) == 4 || obs.P.size(2) == 1),
              s, "P has shape ", shape_string(obs.P), "; expected [", n_p, ", ", m, ", 4] or [", n_p, ", ", m, ", 1]");
  TORCH_CHECK(obs.L.dim() <= 3, s, "L has shape ", shape_string(obs.L), "; expected broadcastable to ",
              shape_string(obs.I));
  try {
    (void)obs.L.expand_as(obs.I);
  } catch (const c10::Error&) {
    TORCH_CHECK(false, s, "L has shape ", shape_string(obs.L), "; expected broadcastable to ", shape_string(obs.I));
  }
  TORCH_CHECK(obs.M.defined() && obs.M.scalar_type() == torch::kBool && obs.M.dim() == 2 && obs.M.size(0) == n_p &&
                  obs.M.size(1) == m,
              s, "M has shape ", shape_string(obs.M), " and dtype ",
              obs.M.defined() ? c10::toString(obs.M.scalar_type()) : "none", "; expected bool [", n_p, ", ", m, "]");
  if (obs.V.defined()) {
    check_shape(obs.V, (s + "V").c_str(), {n_p, m}, "[n_p, m]");
    check_same_dtype(obs.I, (s + "I").c_str(), obs.V, "V");
  }
}

namespace {

/// Read-only views of the observations (I, P, M, V contiguous; L by its broadcast strides).
template <typename scalar_t>
struct ValueInputs {
  const scalar_t* I;
  const scalar_t* P;
  const scalar_t* L;
  const bool* M;
  const scalar_t* V;  ///< null: every light reaches every point
  int64_t m, C, K;
  int64_t L_point, L_image, L_channel;  ///< L's strides once expanded to I's shape (0 where broadcast)
};

/// Where the pass writes (all null: it only checks).
template <typename scalar_t>
struct ValueOutputs {
  scalar_t *cosines = nullptr, *target = nullptr, *radiance = nullptr, *rho_obs = nullptr, *dm_weight = nullptr;
};

bool finite(double x) { return std::isfinite(x); }

/// Observations of points [begin, end): the faults found, and with kWrite the values. Each value is formed by the
/// same float operations, in the same order, as prepare()'s former tensor expressions (left to right):
/// cosines = clamp(P, 0, 1); L' = L V; target = I M; radiance = (L' cos_i) M; rho_obs = where(valid,
/// I / clamp_min(L' cos_i, 1e-30), 0); dm_weight = cos_h valid. M and valid multiply as 0 or 1, so a masked
/// negative value keeps its sign (-0) as it did.
template <typename scalar_t, bool kWrite>
ObservationValueFaults value_pass(const ValueInputs<scalar_t>& in, const ValueOutputs<scalar_t>& out, bool colocated,
                                  int64_t begin, int64_t end) {
  ObservationValueFaults f;
  const auto zero = scalar_t(0), one = scalar_t(1);
  const auto min_dm_cosine = static_cast<scalar_t>(kMinDmCosine);  // compared in I's dtype, as a tensor scalar is
  const auto tiny = static_cast<scalar_t>(1e-30);
  const int64_t m = in.m, C = in.C, K = in.K;
  for (int64_t p = begin; p < end; ++p) {
    for (int64_t j = 0; j < m; ++j) {
      const int64_t o = p * m + j;
      scalar_t cosine[4];
      for (int64_t k = 0; k < K; ++k) {
        const scalar_t x = in.P[o * K + k];
        f.P_not_finite |= !finite(x);
        cosine[k] = std::min(std::max(x, zero), one);  // std::max keeps x when equal: -0 stays -0, as clamp does
        if (kWrite) out.cosines[o * K + k] = cosine[k];
      }
      const scalar_t cos_i = cosine[0];
      const scalar_t cos_h = colocated ? cosine[0] : cosine[2];
      const scalar_t Mf = in.M[o] ? one : zero;
      scalar_t v = one;
      if (in.V) {
        v = in.V[o];
        f.V_not_finite |= !finite(v);
        f.V_outside_unit |= !(v >= zero && v <= one);
      }
      bool lit = true;
      scalar_t Lcos[3];
      for (int64_t c = 0; c < C; ++c) {
        const scalar_t i = in.I[o * C + c];
        scalar_t l = in.L[p * in.L_point + j * in.L_image + c * in.L_channel];
        f.I_not_finite |= !finite(i);
        f.L_not_finite |= !finite(l);
        f.L_negative |= l < zero;
        if (in.V) l = l * v;  // a shadowed light is a dimmer light (docs/design.md 9)
        Lcos[c] = l * cos_i;
        lit = lit && Lcos[c] > zero;
        if (kWrite) {
          out.target[o * C + c] = i * Mf;
          out.radiance[o * C + c] = Lcos[c] * Mf;
        }
      }
      if (!kWrite) continue;
      // DM reads I / (L' cos_i) only where it is meaningful: valid, lit in every channel, not grazing.
      const bool dm_valid = in.M[o] && cos_i >= min_dm_cosine && lit;
      for (int64_t c = 0; c < C; ++c)
        out.rho_obs[o * C + c] = dm_valid ? in.I[o * C + c] / std::max(Lcos[c], tiny) : zero;
      out.dm_weight[o] = cos_h * (dm_valid ? one : zero);
    }
  }
  return f;
}

void merge(ObservationValueFaults& into, const ObservationValueFaults& f) {
  into.I_not_finite |= f.I_not_finite;
  into.P_not_finite |= f.P_not_finite;
  into.L_not_finite |= f.L_not_finite;
  into.L_negative |= f.L_negative;
  into.V_not_finite |= f.V_not_finite;
  into.V_outside_unit |= f.V_outside_unit;
}

/// The pass over every point on at::get_num_threads() threads; `out` null: check only.
template <typename scalar_t>
ObservationValueFaults run_pass(const Observations& obs, const ValueOutputs<scalar_t>* out, bool colocated) {
  const auto I = obs.I.contiguous(), P = obs.P.contiguous(), M = obs.M.contiguous();
  const auto V = obs.V.defined() ? obs.V.contiguous() : obs.V;
  const auto L = obs.L.expand_as(obs.I);
  ValueInputs<scalar_t> in{I.data_ptr<scalar_t>(), P.data_ptr<scalar_t>(), L.data_ptr<scalar_t>(),
                           M.data_ptr<bool>(),     V.defined() ? V.data_ptr<scalar_t>() : nullptr,
                           I.size(1),              I.size(2),
                           P.size(2),              L.stride(0),
                           L.stride(1),            L.stride(2)};
  ObservationValueFaults faults;
  std::mutex lock;
  // ~64 points x m observations per task: small enough to balance two cores, large enough to amortise a task.
  at::parallel_for(0, I.size(0), 64, [&](int64_t begin, int64_t end) {
    const auto f = out ? value_pass<scalar_t, true>(in, *out, colocated, begin, end)
                       : value_pass<scalar_t, false>(in, ValueOutputs<scalar_t>(), colocated, begin, end);
    std::lock_guard<std::mutex> g(lock);
    merge(faults, f);
  });
  return faults;
}

}  // namespace

ObservationValueFaults observation_value_faults(const Observations& obs) {
  ObservationValueFaults f;
  AT_DISPATCH_FLOATING_TYPES(obs.I.scalar_type(), "observation_value_faults",
                             [&] { f = run_pass<scalar_t>(obs, nullptr, /*colocated=*/false); });
  return f;
}

ObservationValues observation_values(const Observations& obs, bool colocated) {
  TORCH_CHECK(colocated || obs.P.size(2) == 4, "observation_values: P has shape ", shape_string(obs.P),
              "; a general (not co-located) capture needs [n_p, m, 4]");
  const auto opt = obs.I.options();
  ObservationValues v;
  v.cosines = torch::empty(obs.P.sizes(), opt);
  v.target = torch::empty(obs.I.sizes(), opt);
  v.radiance = torch::empty(obs.I.sizes(), opt);
  v.rho_obs = torch::empty(obs.I.sizes(), opt);
  v.dm_weight = torch::empty({obs.n_p(), obs.m()}, opt);
  AT_DISPATCH_FLOATING_TYPES(obs.I.scalar_type(), "observation_values", [&] {
    ValueOutputs<scalar_t> out{v.cosines.data_ptr<scalar_t>(), v.target.data_ptr<scalar_t>(),
                               v.radiance.data_ptr<scalar_t>(), v.rho_obs.data_ptr<scalar_t>(),
                               v.dm_weight.data_ptr<scalar_t>()};
    v.faults = run_pass<scalar_t>(obs, &out, colocated);
  });
  return v;
}

}  // namespace den
