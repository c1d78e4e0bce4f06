#pragma once
// Keeping ObservationTerms and ShadowTables in an autograd context between forward and backward.
// Internal to modules/.
#include <den/brdf/microfacet.h>

#include <torch/torch.h>

namespace den {
namespace detail {

using SavedData = decltype(torch::autograd::AutogradContext::saved_data);

/// The shadow tables the kernels hold fixed (Eq. 11), from B* (called in forward, where grad mode is off);
/// empty when shadowing is off. Checks B* and F0 against the options.
ShadowTables held_shadow_tables(const torch::Tensor& B, const torch::Tensor& f0, const ObservationTerms& terms,
                                const BrdfTables& tables);

void save_terms(SavedData& saved, const ObservationTerms& terms, const ShadowTables& st);
ObservationTerms load_terms(const SavedData& saved);
ShadowTables load_shadow_tables(const SavedData& saved);

}  // namespace detail
}  // namespace den
