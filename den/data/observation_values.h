#pragma once
// One pass over the observations for validate() and prepare() (den/data/observations.h): the value checks and
// the per-observation tensors that prepare derives, formed together, point by point, instead of as a dozen tensor
// expressions that each stream [n_p, m, C] through memory. The values are bit-identical to those expressions':
// the same float operations in the same order (written out in observation_values.cpp).
#include <den/data/observations.h>

namespace den {

/// Which of validate()'s value rules some observation breaks (all false: every I, P, L, V value is finite,
/// L >= 0 and V in [0, 1]).
struct ObservationValueFaults {
  bool I_not_finite = false;
  bool P_not_finite = false;
  bool L_not_finite = false;
  bool L_negative = false;
  bool V_not_finite = false;
  bool V_outside_unit = false;

  bool any() const { return I_not_finite || P_not_finite || L_not_finite || L_negative || V_not_finite || V_outside_unit; }
};

/// The shape, dtype and broadcast rules of validate(), without reading a value: what the passes below assume.
void validate_layout(const Observations& obs, const std::string& source);

/// The value faults of `obs` (its layout valid: validate_layout), in one pass.
ObservationValueFaults observation_value_faults(const Observations& obs);

/// prepare()'s per-observation tensors, all in I's dtype, contiguous:
/// - cosines [n_p, m, K]: P clamped to [0, 1];
/// - target [n_p, m, C]: I M;
/// - radiance [n_p, m, C]: (L V) (i.n) M, i.n clamped to [0, 1] (den/data/radiance.h);
/// - rho_obs [n_p, m, C]: I / max((L V) (i.n), 1e-30) where DM uses the observation (M, i.n >= kMinDmCosine and
///   (L V) (i.n) > 0 in every channel), else 0;
/// - dm_weight [n_p, m]: h.n (co-located: i.n), clamped to [0, 1], where DM uses the observation, else 0.
struct ObservationValues {
  torch::Tensor cosines, target, radiance, rho_obs, dm_weight;
  ObservationValueFaults faults;  ///< when faults.any(), the values above are not to be used
};

/// The values above and the faults, in one pass over `obs` (its layout valid, and P [n_p, m, 4] unless
/// `colocated`).
ObservationValues observation_values(const Observations& obs, bool colocated);

}  // namespace den
