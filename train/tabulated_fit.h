#pragma once
// A fit on den's tabulated model (docs/design.md 3): per-point blend weights z over bases B* [n_s + 1, n_c, C].
// DEN's result (z from its encoder) and IO's take this form, so they render, report and save alike.
#include <den/model/tabulated_svbrdf.h>
#include <den/train/fitted_svbrdf.h>

namespace den {

/// z [n_p, n_c] (>= 0; rows on the simplex from DEN's encoder and IO, free in scale from refine_weights) over
/// `model` (a snapshot is kept, so later changes to the model's B* do not reach the fit). Rendered in the model's dtype through RP's kernel (render_svbrdf).
std::unique_ptr<FittedSvbrdf> make_tabulated_fit(const std::string& method, const torch::Tensor& z,
                                                 const TabulatedSvbrdf& model);

/// The model of a fit made by make_tabulated_fit or load_tabulated_fit (DEN's, IO's); nullptr for another fit.
const TabulatedSvbrdf* tabulated_model(const FittedSvbrdf& fit);

/// Rebuild from FittedSvbrdf::state(): "B", "z", "f0" and the options "n_s", "n_t", "shadowing", "fresnel",
/// "colocated" (0-d tensors); `method` names the fit. Missing or mis-shaped entries raise an error naming them.
std::unique_ptr<FittedSvbrdf> load_tabulated_fit(const std::string& method,
                                                 const std::map<std::string, torch::Tensor>& state);

/// basis.json of a tabulated model: per basis and channel the NDF samples, k_d and k_s, with the sample angles.
nlohmann::json tabulated_basis_json(const TabulatedSvbrdf& model);

/// basis.csv: one row per NDF sample (k, theta_h, then D per basis and channel) and a last row of k_d.
std::string tabulated_basis_csv(const torch::Tensor& B);

}  // namespace den
