#pragma once
// What the reflectance model needs from the geometry of each observation (docs/design.md 3), computed once from the
// cosines P and independent of B*: the NDF and shadowing lookups, Schlick's (1 - i.h)^5 and DM's weight h.n.
#include <den/brdf/brdf_options.h>
#include <den/brdf/shadowing.h>

namespace den {

/// All tensors are [n_p, m]; those of a term that is off are undefined. `options` records what the terms were
/// built for: a model (den::TabulatedSvbrdf) refuses terms built for other options, so a lookup can never index
/// a table of another size.
struct ObservationTerms {
  BrdfOptions options;
  TableLookup h;           ///< NDF lookup of theta_h (co-located: theta_i)
  TableLookup i;           ///< shadowing lookup of cos(theta_i)   (shadowing on)
  TableLookup o;           ///< shadowing lookup of cos(theta_o)   (shadowing on, not co-located)
  torch::Tensor schlick;   ///< (1 - i.h)^5                        (Fresnel on, not co-located)
  torch::Tensor inv_cos;   ///< 1 / (4 max(i.n, c) max(o.n, c))   (shadowing off), c = kMinCosine
  torch::Tensor cos_h;     ///< h.n: the DM layer's weight w

  int64_t n_p() const { return h.index.size(0); }
  int64_t m() const { return h.index.size(1); }
  /// The terms of the points in `points` (int64 [k]).
  ObservationTerms select(const torch::Tensor& points) const;
  /// The terms of the images in `images` (int64 [k], along dim 1).
  ObservationTerms select_images(const torch::Tensor& images) const;
  /// Per point, the observations `order` [n_p, m'] (int64 indices along dim 1, one row per point).
  ObservationTerms gather_observations(const torch::Tensor& order) const;
  /// The floating terms in `dtype` (the lookups' indices stay int64).
  ObservationTerms to(torch::ScalarType dtype) const;
};

/// Build the terms from P: [n_p, m, 4] cosines (i.n, o.n, h.n, i.h), or [n_p, m, 1] (i.n) for a co-located
/// capture (options.colocated must then be true). Floating; cosines are clamped to [0, 1].
ObservationTerms make_observation_terms(const torch::Tensor& P, const BrdfOptions& options);
/// The same from cosines already clamped to [0, 1] and checked finite (prepare's, den/data/observation_values.h):
/// no second clamped copy of P.
ObservationTerms make_observation_terms_of_clamped(const torch::Tensor& P01, const BrdfOptions& options);

/// Whether two option sets build the same terms and tables (n_s, n_t, shadowing, Fresnel, co-located).
bool same_model_terms(const BrdfOptions& a, const BrdfOptions& b);

/// "n_s 90, n_t 64, shadowing on, Fresnel on, general" (for error messages).
std::string describe(const BrdfOptions& options);

}  // namespace den
