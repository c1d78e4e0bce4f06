#pragma once
// Ashikhmin et al. 2000 shadowing from a tabulated NDF (docs/design.md 3, paper Eq. 4-5):
//   S(k) = (k.n) k_s / Lambda(k),  Lambda(k) = integral of max(k.h, 0) D(h) dw_h,
// with Lambda linear in the table: Lambda = A D at n_t directions, interpolated between them.
#include <den/brdf/ndf_table.h>

namespace den {

/// The constant quadratures of an (n_s, n_t) model, in one dtype.
/// The shadowing grid is uniform in mu = cos(theta_k): mu_t = t / (n_t - 1). Linear interpolation in mu keeps
/// the bound Lambda(k) >= (k.n) k_s (it holds at the nodes and both sides are linear in mu between them), so
/// S <= 1 holds for the interpolant too, and mu = 1 hits the last node exactly, where A's row equals q: S(n) = 1.
struct BrdfTables {
  int64_t n_s = 0;
  int64_t n_t = 0;
  torch::Tensor q;          ///< [n_s]: k_s = q . D
  torch::Tensor A;          ///< [n_t, n_s]: Lambda(mu_t) = A[t] . D
  torch::Tensor q_unit;     ///< []: k_s of the all-ones table (sum of q)
  torch::Tensor A_unit;     ///< [n_t]: Lambda of the all-ones table (row sums of A)
};

/// The tables for n_s NDF samples and n_t shadowing directions (both >= 2), in dtype (float32 or float64).
/// Computed in float64 and cached, so repeated calls are cheap.
BrdfTables make_brdf_tables(int64_t n_s, int64_t n_t, torch::ScalarType dtype = torch::kFloat32);

/// The shadowing matrix alone, float64 [n_t, n_s] (see BrdfTables).
torch::Tensor shadowing_matrix(int64_t n_s, int64_t n_t);

/// Lookup of cos(theta_k) (any shape, clamped to [0, 1]) into the n_t-node shadowing grid.
TableLookup shadow_lookup(const torch::Tensor& cos_theta, int64_t n_t);

/// Per basis and colour, the two quantities the stable form needs (docs/design.md 3):
///   ks [n_c, C] and lambda [n_t, n_c, C], so that S(k) / (k.n) = ks / lambda(k).
/// No regulariser is added: for a non-negative, non-zero column lambda is exactly A D (A > 0 entry by entry, so
/// Lambda > 0), and S is the plain ratio at any scale of the table. Only a column whose A D vanishes at some
/// node (magnitude below the dtype's smallest normal number: an all-zero, pure-diffuse basis, or a table so
/// small that its products are denormal) has no shadowing of its own (0 / 0): it takes the all-ones table's
/// lambda, the shadowing of a flat lobe (S does not depend on the table's scale). ks is lambda's last row
/// either way, so S(n) = 1 exactly.
struct ShadowTables {
  torch::Tensor ks;      ///< [n_c, C]
  torch::Tensor lambda;  ///< [n_t, n_c, C]
};

/// ShadowTables of an NDF table D [n_s, n_c, C] (the first n_s rows of B*). Differentiable in D (a flat-lobe
/// column is constant in D: its S jumps at D = 0, S(cD) = S(D) for every c > 0).
ShadowTables shadow_tables(const torch::Tensor& D, const BrdfTables& tables);

/// S(k) for cos(theta_k) [X] of the bases in D [n_s, n_c, C]: returns [X, n_c, C], 0 <= S <= 1,
/// S = 1 at cos = 1 (the normal) and 0 at cos = 0.
torch::Tensor shadowing(const torch::Tensor& cos_theta, const torch::Tensor& D, const BrdfTables& tables);

}  // namespace den
