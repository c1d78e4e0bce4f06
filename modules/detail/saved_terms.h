#pragma once
// Keeping ObservationTerms and ShadowTables in an autograd context between forward and backward.
// Internal to modules/.
#include <den/brdf/observation_terms.h>

#include <torch/torch.h>

namespace den {
namespace detail {

using SavedData = decltype(torch::autograd::AutogradContext::saved_data);

void save_terms(SavedData& saved, const ObservationTerms& terms, const ShadowTables& st);
ObservationTerms load_terms(const SavedData& saved);
ShadowTables load_shadow_tables(const SavedData& saved);

}  // namespace detail
}  // namespace den
