#pragma once
// A fit on den's tabulated model (DESIGN.md 3): per-point blend weights z over bases B* [n_s + 1, n_c, C].
// DEN's result (z from its encoder) and IO's take this form, so they render, report and save alike.
#include <train/baseline.h>

namespace den {

/// z [n_p, n_c] (rows on the simplex), B [n_s + 1, n_c, C] (rows 0..n_s-1 the NDF, row n_s k_d), Schlick f0,
/// and the model's options (brdf.n_s() must match B). Kept and rendered in B's dtype (through RP's kernel).
std::unique_ptr<FittedSvbrdf> make_tabulated_fit(const std::string& method, const torch::Tensor& z,
                                                 const torch::Tensor& B, double f0, const BrdfOptions& brdf);

/// Rebuild from FittedSvbrdf::state(): "B", "z", "f0" and the options "n_s", "n_t", "shadowing", "fresnel",
/// "colocated" (0-d tensors); `method` names the fit. Missing or mis-shaped entries raise an error naming them.
std::unique_ptr<FittedSvbrdf> load_tabulated_fit(const std::string& method,
                                                 const std::map<std::string, torch::Tensor>& state);

/// basis.json of a tabulated B*: per basis and channel the NDF samples, k_d and k_s, with the sample angles.
nlohmann::json tabulated_basis_json(const torch::Tensor& B, double f0);

/// basis.csv: one row per NDF sample (k, theta_h, then D per basis and channel) and a last row of k_d.
std::string tabulated_basis_csv(const torch::Tensor& B);

}  // namespace den
