#pragma once
// DSC: discrete spatial clustering in the manner of Lensch et al. 2003 (docs/design.md 7). Hard clusters of the
// per-point diffuse colour (k-means++ in RGB, the same start as DEN's), one parametric Cook-Torrance BRDF per
// cluster:
//   rho(i, o) = k_d / pi + k_s D(theta_h; alpha) G1(i) G1(o) F(i.h; F0) / (4 (i.n)(o.n)),
// D the normalised Beckmann NDF exp(-tan^2 / alpha^2) / (pi alpha^2 cos^4) (integral of (h.n) D dw = 1, the
// lobe of den::beckmann_ndf, so alpha and k_s mean what they mean in den::AnalyticLobe), G1 the exact
// Smith masking of that NDF (the erf form; Smith's G1 = (k.n) / integral max(k.h, 0) D dw is the Ashikhmin
// shadowing of docs/design.md 3 for this lobe), F Schlick's. k_d and k_s per channel; alpha and F0 per cluster.
//
// Fitting, per cluster: for fixed (alpha, F0) the model is linear in (k_d, k_s) per channel, a two-variable
// non-negative least squares solved in closed form; (alpha, F0) are searched over a log-spaced grid (one pass over
// the data per alpha serves every F0: the normal equations are quadratic in F0) and refined by golden-section
// searches in log alpha and log F0. Then (Lensch's reassignment) every point moves to the cluster whose BRDF
// explains its observations best and the clusters are refitted, until no label changes.
#include <den/brdf/cook_torrance.h>
#include <den/train/baselines/baseline.h>
#include <den/train/baselines/dsc_model.h>

namespace den {

/// Fit DSC to the prepared training observations (any C in {1, 3}, float32 or float64; computed in float64).
/// options: n_c clusters, seed (k-means++), f0 (the Schlick F0 each cluster starts from, and
/// holds in a co-located rig, where i.h = 1 hides F0 in k_s), max_iterations
/// (1: the k-means clusters only, no reassignment), seconds, on_iteration. The trace has one point at the
/// k-means start (each cluster's mean diffuse colour, no specular) and one after each fit-and-reassign pass.
std::unique_ptr<FittedSvbrdf> fit_dsc(const PreparedObservations& train, const BaselineOptions& options);

}  // namespace den
