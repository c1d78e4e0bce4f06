#pragma once
// den's fitted appearance: the n_c tabulated basis BRDFs of docs/design.md 2-3 as one value type.
//   B*  [n_s + 1, n_c, C]  per basis and colour, n_s NDF samples (rows 0..n_s-1) and k_d (row n_s);
//   F0  [n_c]              Schlick's F0 per basis (fixed, not fitted);
//   the options            n_s, n_t, shadowing, Fresnel, co-located, against which the layers check the
//                          prepared observations they are given;
//   the derived tables     the quadratures q and A of (n_s, n_t) and, per basis and colour, k_s and Lambda of B*
//                          (docs/design.md 3), built with the model and rebuilt whenever B* has changed since (an
//                          optimiser step, a copy, a load, a change of dtype).
// The model is the one home of the options and F0: DEN's layers (modules/den.h) are built from one and hold
// theirs over their own B*; IO's start reads them from DEN's.
// Per-point blend weights z are not part of the model: DEN's encoder makes them, IO solves for them.
//
// The model holds B* by reference (a torch::Tensor shares its storage): a layer wraps its own parameter, and an
// in-place update of it is seen at the next use, which rebuilds the derived tables.
#include <den/brdf/observation_terms.h>

#include <string>

namespace den {

class TabulatedSvbrdf {
 public:
  TabulatedSvbrdf() = default;
  /// B [n_s + 1, n_c, C] (C = 1 or 3, float32 or float64, finite, on the CPU), F0 [n_c] or one value for every
  /// basis; `who` names the model in errors; `given_f0` the value F0 was asked as (given_f0(); default: basis
  /// 0's F0 as stored). Validates and builds the derived tables.
  TabulatedSvbrdf(torch::Tensor B, torch::Tensor f0, const BrdfOptions& options, const std::string& who = "B",
                  c10::optional<double> given_f0 = c10::nullopt);
  TabulatedSvbrdf(torch::Tensor B, double f0, const BrdfOptions& options, const std::string& who = "B");
  /// The layers' neutral start: flat grey diffuse (k_d 0.5), no specular, n_c >= 1 bases of `channels` (1 or 3)
  /// colours, B* and F0 (every basis's `f0`) in torch's default dtype (float32), as a module's parameters are
  /// made; an initialisation then sets B* (DenImpl::set_basis).
  static TabulatedSvbrdf neutral(int64_t n_c, int64_t channels = 3, const BrdfOptions& options = {},
                                 double f0 = 0.04);

  bool defined() const { return B_.defined(); }
  const torch::Tensor& basis() const { return B_; }
  /// F0 [n_c] in B*'s dtype.
  torch::Tensor f0() const;
  /// The F0 the model was asked for, as a double (one value for every basis), before F0 [n_c] stored it in a
  /// tensor's dtype (the layers keep it in float32): what fingerprints record and the float64 solvers started
  /// from the model (IO's start) use. Kept by snapshot and the layers built from the model.
  double given_f0() const { return given_f0_; }
  const BrdfOptions& options() const { return options_; }
  int64_t n_s() const { return options_.n_s(); }
  int64_t n_c() const { return B_.size(1); }
  int64_t channels() const { return B_.size(2); }
  torch::ScalarType dtype() const { return B_.scalar_type(); }
  /// The NDF tables [n_s, n_c, C] and the albedos [n_c, C] (views of B*).
  torch::Tensor ndf() const { return B_.narrow(0, 0, n_s()); }
  torch::Tensor kd() const { return B_.select(0, n_s()); }

  /// The quadratures q, A of (n_s, n_t) in B*'s dtype.
  const BrdfTables& tables() const;
  /// k_s and Lambda of the current B*, detached: the S that Eq. 11 holds fixed within a step. Empty when
  /// shadowing is off. Rebuilt (and B* checked for NaN and Inf) when B* changed since the last call.
  const ShadowTables& shadow() const;

  /// A copy that shares nothing with this one (B* detached and cloned), in `dtype` (default: B*'s).
  TabulatedSvbrdf snapshot(c10::optional<torch::ScalarType> dtype = c10::nullopt) const;

  /// Refuse terms built for other options (a lookup into a table of another size would read past its end).
  void check_terms(const ObservationTerms& terms, const std::string& who) const;

 private:
  void refresh() const;

  torch::Tensor B_, f0_;
  double given_f0_ = 0.0;
  BrdfOptions options_;
  // The derived tables and what they were built from (B*'s version counter, storage and dtype).
  mutable BrdfTables tables_;
  mutable ShadowTables shadow_;
  mutable int64_t built_version_ = -1;
  mutable const void* built_data_ = nullptr;
  mutable torch::ScalarType built_dtype_ = torch::kFloat32;
};

}  // namespace den
