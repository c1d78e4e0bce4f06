#include <den/brdf/shadowing.h>

#include <den/util/checks.h>

#include <limits>
#include <map>
#include <mutex>
#include <utility>

namespace den {
namespace {

// g(theta_k, theta_h) = integral over phi_h of max(k.h, 0), with k.h = a cos(phi) + b,
// a = sin(theta_k) sin(theta_h), b = cos(theta_k) cos(theta_h): 2 pi b where the whole circle is lit (a <= b),
// otherwise 2 (a sin(phi0) + b phi0) with cos(phi0) = -b / a.
torch::Tensor phi_integral(const torch::Tensor& cos_k, const torch::Tensor& theta_h) {
  auto sin_k = torch::sqrt((1.0 - cos_k * cos_k).clamp_min(0.0));
  auto a = sin_k * torch::sin(theta_h);
  auto b = cos_k * torch::cos(theta_h);
  auto full = 2.0 * M_PI * b;
  // Where a <= b the partial branch is unused; the clamp keeps its acos argument in range there.
  auto ratio = (-b / a.clamp_min(1e-300)).clamp(-1.0, 1.0);
  auto phi0 = torch::acos(ratio);
  auto partial = 2.0 * (a * torch::sin(phi0) + b * phi0);
  return torch::where(a <= b, full, partial);
}

struct CachedTables {
  torch::Tensor q, A;
};
}  // namespace

torch::Tensor shadowing_matrix(int64_t n_s, int64_t n_t) {
  check_table_size(n_s, "n_s");
  check_table_size(n_t, "n_t");
  auto mu = torch::linspace(0.0, 1.0, n_t, torch::kFloat64);  // [n_t]
  // Lambda(theta_k) = int_0^{pi/2} g(theta_k, theta_h) sin(theta_h) D(theta_h) dtheta_h, dtheta_h = pi u du.
  auto A = integrate_against_table_basis(n_s, [&](const torch::Tensor& u) {
    auto theta_h = (M_PI_2 * u * u).unsqueeze(1);  // [N, 1]
    auto g = phi_integral(mu.unsqueeze(0), theta_h);  // [N, n_t]
    return g * torch::sin(theta_h) * (M_PI * u.unsqueeze(1));
  });
  // At the normal, max(n.h, 0) = n.h and Lambda = k_s: use q itself so that S(n) = 1 holds to the last bit.
  A[n_t - 1].copy_(specular_weights(n_s));
  return A;
}

BrdfTables make_brdf_tables(int64_t n_s, int64_t n_t, torch::ScalarType dtype) {
  check_table_size(n_s, "n_s");
  check_table_size(n_t, "n_t");
  static std::mutex mutex;
  static std::map<std::pair<int64_t, int64_t>, CachedTables> cache;
  CachedTables c;
  {
    std::lock_guard<std::mutex> lock(mutex);
    auto it = cache.find({n_s, n_t});
    if (it == cache.end()) {
      torch::NoGradGuard no_grad;
      it = cache.emplace(std::make_pair(n_s, n_t), CachedTables{specular_weights(n_s), shadowing_matrix(n_s, n_t)})
               .first;
    }
    c = it->second;
  }
  BrdfTables t;
  t.n_s = n_s;
  t.n_t = n_t;
  t.q = c.q.to(dtype);
  t.A = c.A.to(dtype);
  t.q_unit = c.q.sum().to(dtype);
  t.A_unit = c.A.sum(1).to(dtype);
  return t;
}

TableLookup shadow_lookup(const torch::Tensor& cos_theta, int64_t n_t) {
  check_table_size(n_t, "n_t");
  TORCH_CHECK(cos_theta.is_floating_point(), "shadow_lookup: cos_theta must be floating, got ",
              cos_theta.scalar_type());
  auto t = cos_theta.clamp(0.0, 1.0) * static_cast<double>(n_t - 1);
  auto index = t.floor().clamp_max(static_cast<double>(n_t - 1));
  auto weight = (t - index).clamp(0.0, 1.0).masked_fill(index >= static_cast<double>(n_t - 1), 0.0);
  return {index.to(torch::kInt64), weight};
}

ShadowTables shadow_tables(const torch::Tensor& D, const BrdfTables& tables) {
  check_shape(D, "D", {tables.n_s, -1, -1}, "[n_s, n_c, C]");
  const auto dtype = D.scalar_type();
  auto A = tables.A.to(dtype);
  auto flat = D.reshape({tables.n_s, -1});  // [n_s, n_c * C]
  auto lambda = torch::matmul(A, flat).reshape({tables.n_t, D.size(1), D.size(2)});
  // Degenerate columns. Every entry of A is > 0, so Lambda > 0 at every node for any non-negative, non-zero
  // table, and S = mu k_s / Lambda is well defined and independent of the table's scale (S(cD) = S(D)). Only a
  // column whose Lambda vanishes at some node (|Lambda| below the dtype's smallest normal number) has none: an
  // all-zero (pure-diffuse) table gives 0 / 0, and a table so small that its products are denormal has lost
  // their precision. Such a column takes the all-ones table's Lambda, the flat lobe's S. Every other column is
  // A D untouched: no regulariser is added, so S of a non-zero table is the plain ratio to the last bit at any
  // scale (an absolute floor, however small, moves S by ~floor / k_s: 1e-10 moved a delta lobe's S at
  // 89.99 deg from 0.857 to 0.519). The magnitude is tested, not the sign: a finite-difference probe that
  // pushes a sample below 0 (and a small Lambda negative) must see a continuous function, as before; and
  // |NaN| < tiny is false, so a NaN table stays NaN instead of looking flat. The test is on the detached
  // values; torch::where passes the gradient to the kept column, so the exact mode differentiates A D as
  // before, and a flat column's S is constant in D (it jumps at D = 0 whatever is done there).
  const double tiny = dtype == torch::kFloat64 ? std::numeric_limits<double>::min()
                                               : static_cast<double>(std::numeric_limits<float>::min());
  auto degenerate = (lambda.detach().abs() < tiny).any(0, /*keepdim=*/true);  // [1, n_c, C]
  auto flat_lobe = tables.A_unit.to(dtype).reshape({tables.n_t, 1, 1}).expand_as(lambda);
  lambda = torch::where(degenerate, flat_lobe, lambda);
  // k_s = Lambda(n): A's last row is q (mu = 1 is the last node), and A_unit's last entry is q's sum. Taking it
  // from the same tensor, instead of a separate q . D, makes S(n) = k_s / Lambda(n) = 1 to the bit whatever
  // order the BLAS sums in (a 1 x n_s product and an n_t x n_s one can round differently).
  auto ks = lambda.select(0, tables.n_t - 1).clone();
  return {ks, lambda};
}

torch::Tensor shadowing(const torch::Tensor& cos_theta, const torch::Tensor& D, const BrdfTables& tables) {
  auto st = shadow_tables(D, tables);
  auto lookup = shadow_lookup(cos_theta, tables.n_t);
  auto lambda = interpolate_table(st.lambda, lookup);  // [X, n_c, C]
  auto mu = cos_theta.clamp(0.0, 1.0).to(D.scalar_type());
  for (int64_t d = 0; d < 2; ++d) mu = mu.unsqueeze(-1);
  // The bound S <= 1 holds exactly for the interpolant; the clamp only removes rounding past 1.
  return (mu * st.ks / lambda).clamp(0.0, 1.0);
}

}  // namespace den
