#pragma once
// A fitted tabulated model (den/model/tabulated_svbrdf.h) as a BRDF the renderers evaluate: per point
//   f(i, o) = sum_c z_c rho_c(i, o),
// rho_c the model's basis BRDFs (den/brdf/microfacet.h) at the cosines (i.n, o.n, h.n, i.h) of the world-space
// directions, z the point's blend weights: given per point (tabulated_brdf) or read from a weight texture at the
// hit's uv (tabulated_surface: how den relight renders a mesh capture's fit from any camera).
#include <den/model/tabulated_svbrdf.h>
#include <den/render/environment_shading.h>
#include <den/render/mesh_render.h>
#include <den/scene/texture_map.h>

namespace den {

/// The model as the renderers need it: general (not co-located), float64, its derived tables built (so that
/// renders on several threads only read it). A co-located model knows only i = o: its F0 is folded into the NDF
/// scale (docs/design.md 3), so its general form is the same tables with Fresnel off, F = 1 (F(i.h = 1) = F0 already
/// in D). Off the axis that form lacks Schlick's rise towards grazing i.h and the capture never tested it:
/// `*extrapolated`, if given, is set true for a co-located model, so a caller can say so.
TabulatedSvbrdf relightable_model(const TabulatedSvbrdf& model, bool* extrapolated = nullptr);

/// f at k points with weights z [k_points, n_c] (rows indexed by `point`), 0 where i or o is below the horizon.
/// The model must be general (see relightable_model).
WorldBrdf tabulated_brdf(const TabulatedSvbrdf& model, const torch::Tensor& z);

/// The model's lobe sampler (den/render/lobe_sampling.h) for points of weights z [k_points, n_c] (rows indexed by
/// `point`), and for surface hits with z(uv) read from `weights`: environment maps sample the fitted lobes.
BrdfSampling tabulated_sampling(const TabulatedSvbrdf& model, const torch::Tensor& z);
SurfaceSampling tabulated_surface_sampling(const TabulatedSvbrdf& model, const TextureMap& weights);

/// f at surface hits with z(uv) read from `weights` (a TextureMap of [S, S, n_c] blend weights; uvs where none
/// of the four texels is filled read 0 and render black). The model must be general.
SurfaceBrdf tabulated_surface(const TabulatedSvbrdf& model, const TextureMap& weights);

}  // namespace den
