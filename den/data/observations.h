#pragma once
// The one interface between capture loaders and the model (docs/design.md 2): the observation tensors I, P, L, M.
// A loader (DiLiGenT, the synthetic generator, a multi-view mesh capture) fills an Observations; the model
// only ever sees a PreparedObservations built from it.
#include <den/brdf/observation_terms.h>

#include <string>
#include <vector>

namespace den {

struct Observations {
  torch::Tensor I;  ///< [n_p, m, C] linear pixel values, C = 1 or 3, float32 or float64
  torch::Tensor P;  ///< [n_p, m, 4] cosines (i.n, o.n, h.n, i.h), or [n_p, m, 1] (i.n) when co-located
  torch::Tensor L;  ///< [n_p, m, C] irradiance (broadcastable to I's shape)
  torch::Tensor M;  ///< [n_p, m] bool: observation valid
  /// [n_p, m] the light's visibility from the point, in [0, 1], same dtype as I (docs/design.md 9: I^ = V rho L (i.n));
  /// undefined: 1 everywhere (no geometry to cast shadows). A factor of the radiance, never trained.
  torch::Tensor V;

  int64_t n_p() const { return I.size(0); }
  int64_t m() const { return I.size(1); }
  int64_t channels() const { return I.size(2); }
};

/// Check shapes, dtypes and finiteness; `source` names where the data came from in every message.
void validate(const Observations& obs, const std::string& source = "observations");

/// What the layers, the baselines and the metrics consume, derived once from Observations (all [n_p, m, ...],
/// dtype of I). terms.options records the model options it was prepared for; the layers refuse another model.
struct PreparedObservations {
  ObservationTerms terms;
  torch::Tensor cosines;    ///< [n_p, m, 4] or [n_p, m, 1]: P clamped to [0, 1] (the parametric baselines' input)
  torch::Tensor target;     ///< [n_p, m, C]: I, zero where masked
  torch::Tensor radiance;   ///< [n_p, m, C]: V L (i.n) M, the factor from reflectance to pixel
  torch::Tensor rho_obs;    ///< [n_p, m, C]: observed reflectance I / (V L (i.n)), zero where dm_weight is 0
  torch::Tensor dm_weight;  ///< [n_p, m]: M (h.n) where rho_obs is meaningful (V > 0 among it), else 0 (DM's w)
  torch::Tensor mask;       ///< [n_p, m] bool: M

  int64_t n_p() const { return target.size(0); }
  int64_t m() const { return target.size(1); }
  int64_t channels() const { return target.size(2); }
  /// Number of valid observation values (valid observations times channels): the MSE's denominator.
  int64_t n_values() const;
  /// The rows of the points in `points` (int64 [k]).
  PreparedObservations select(const torch::Tensor& points) const;
  /// The observations of the images in `images` (0-based, along dim 1), e.g. a training or held-out split.
  PreparedObservations select_images(const std::vector<int64_t>& images) const;
  /// The same observations with each point's valid ones first and the columns no point needs dropped:
  /// m' = the largest valid count of a point. Column j then no longer means image j (per-image metrics need the
  /// original), but every per-point sum is unchanged: what training reads when most observations are masked
  /// (a multi-view capture sees each texel in a fraction of the views), at m' / m of the cost.
  PreparedObservations compacted() const;
  /// The same observations in another floating dtype (masks and lookup indices unchanged).
  PreparedObservations to(torch::ScalarType dtype) const;
  torch::ScalarType dtype() const { return target.scalar_type(); }
};

/// Every defined tensor of `p` by name ("target", "radiance", "rho_obs", "dm_weight", "mask", "cosines", and the
/// terms' "h.index", "h.weight", "i.index", "i.weight", "o.index", "o.weight", "schlick", "inv_cos", "cos_h"),
/// as stored: what a file of observations holds.
std::vector<std::pair<std::string, torch::Tensor>> observation_fields(const PreparedObservations& p);
/// Set the field `name` (one of observation_fields' names) of `p` to `t`.
void set_observation_field(PreparedObservations& p, const std::string& name, torch::Tensor t);
bool known_observation_field(const std::string& name);
/// Whether the field holds lookup indices (int64) rather than values.
bool is_lookup_index(const std::string& name);

/// Below this i.n, DM leaves an observation out: I / (L (i.n)) there amplifies pixel noise more than 1000-fold.
/// RP still renders it (the shadowed form is finite at any angle).
constexpr double kMinDmCosine = 1e-3;

PreparedObservations prepare(const Observations& obs, const BrdfOptions& options,
                             const std::string& source = "observations");

}  // namespace den
