#include <den/train/app/shadow_refine.h>

#include <den/data/radiance.h>
#include <den/io/files.h>
#include <den/train/validation_split.h>
#include <den/brdf/microfacet.h>
#include <den/modules/basis_normal_equations.h>
#include <den/modules/reprojection_function.h>
#include <den/solve/nonnegative_qp.h>
#include <den/train/baselines/io.h>
#include <den/train/tabulated_fit.h>

#include <array>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <sstream>

namespace den {
namespace {
constexpr int64_t kLitChunk = 1024;  // points per chunk: bounds the [p, m, n_c, C] renderings

/// The first fit's tables: IO with n_c bases and `iterations` alternations on a seeded subsample of points.
std::unique_ptr<FittedSvbrdf> first_fit(const Capture& c, const CaptureSplit& split, const ShadowRefineOptions& o) {
  const auto& train = split.prep_train;
  auto gen = at::detail::createCPUGenerator(o.seed());
  const int64_t n_p = train.n_p();
  const auto points = torch::randperm(n_p, gen, torch::kInt64).slice(0, 0, std::min(o.points(), n_p));
  const auto base = BaselineOptions().n_c(o.n_c()).seed(o.seed()).f0(c.f0);
  return fit_io(train.select(points), BaselineOptions(base).max_iterations(o.iterations()));
}

/// The first fit's rendering of the training images at the points `rows` as if every light reached every point
/// [rows, m', C]: each point's exact z under the first fit's tables (IO's z step: the least squares over the
/// simplex, through the height field's V), in one pass over chunks of points that renders as it solves.
torch::Tensor lit_rendering(const Capture& c, const CaptureSplit& split, const TabulatedSvbrdf& model,
                            const torch::Tensor& rows) {
  const auto train = split.prep_train.select(rows);
  const int64_t n_p = train.n_p(), m = train.m(), C = train.channels(), n_c = model.n_c();
  // every light reaching every point: the training images' radiance without V, formed at `rows` only (radiance
  // is per observation, so selecting first gives the same values without an [n_p, m, C] pass)
  const auto images = torch::tensor(split.train);
  const auto at = [&](const torch::Tensor& t) { return t.index_select(0, rows).index_select(1, images); };
  Observations lit;
  lit.I = at(c.obs.I);
  lit.P = at(c.obs.P);
  lit.L = at(c.obs.L.expand_as(c.obs.I));
  lit.M = at(c.obs.M);
  const auto lit_radiance = radiance(lit, /*visibility=*/false);
  auto out = torch::empty({n_p, m, C}, torch::kFloat64);
  const auto z0 = torch::full({kLitChunk, n_c}, 1.0 / static_cast<double>(n_c), torch::kFloat64);
  for (int64_t s = 0; s < n_p; s += kLitChunk) {
    const auto idx = torch::arange(s, std::min(n_p, s + kLitChunk), torch::kInt64);
    auto chunk = train.select(idx).to(torch::kFloat64);  // as IO solves: in float64
    const int64_t p = chunk.n_p();
    const auto ne = basis_normal_equations(model, chunk).all;  // the layers' kernel: H, g of each point
    const auto z = solve_nonnegative_qp(ne.H, ne.g, NonnegativeQp::Simplex, z0.narrow(0, 0, p)).x;  // [p, n_c]
    chunk.radiance = lit_radiance.index_select(0, idx).to(torch::kFloat64);  // (zero where masked, as before)
    out.narrow(0, s, p).copy_(reprojection(z, model, chunk));  // RP's kernel under the lit radiance
  }
  return out;
}

/// sum((I - V R)^2) over valid observations (V [n_p, k], the others [n_p, k, C]).
double masked_sse(const torch::Tensor& I, const torch::Tensor& R, const torch::Tensor& V, const torch::Tensor& M) {
  return ((I - V.unsqueeze(-1) * R).pow(2) * M.unsqueeze(-1)).sum().item<double>();
}

}  // namespace

ShadowRefinement refine_shadows(const Capture& c, const CaptureSplit& split, const ShadowRefineOptions& o) {
  const auto start = std::chrono::steady_clock::now();
  ShadowRefinement r;
  const int64_t n_train = static_cast<int64_t>(split.train.size());
  const bool eligible = c.obs.V.defined() && c.light_dirs.defined() && c.normals.defined() &&
                        n_train >= 2 * o.validation_every() && split.prep_train.n_p() >= 1;
  if (!eligible) return r;
  r.tried = true;
  torch::NoGradGuard no_grad;
  const auto images = torch::tensor(split.train);
  const auto tables = first_fit(c, split, o);
  const auto& model = *tabulated_model(*tables);
  const auto L = c.light_dirs.index_select(0, images);
  // The training images' photographs, masks and height-field V at the points `rows`, in float64.
  auto photos = [&](const torch::Tensor& rows) {
    auto at = [&](const torch::Tensor& t) { return t.index_select(0, rows).index_select(1, images); };
    return std::array<torch::Tensor, 3>{at(c.obs.I).to(torch::kFloat64), at(c.obs.M), at(c.obs.V).to(torch::kFloat64)};
  };
  // The decision, on evenly spaced points (every (n_p / decision_points)-th): horizons fitted to every
  // validation_every-th training image's complement, scored on those images.
  const int64_t n_p = c.obs.n_p();
  const int64_t stride = o.decision_points() > 0 ? std::max<int64_t>(1, n_p / o.decision_points()) : 1;
  const auto sample = torch::arange(0, n_p, stride, torch::kInt64);
  r.validation_points = sample.size(0);
  {
    const auto R = lit_rendering(c, split, model, sample);
    const auto [I, M, Vg] = photos(sample);
    const auto split = validation_split(n_train, o.validation_every());
    const auto f = torch::tensor(split.fit), v = torch::tensor(split.validate);
    auto cols = [](const torch::Tensor& t, const torch::Tensor& idx) { return t.index_select(1, idx); };
    const auto trial = fit_shadow_horizons(cols(I, f), cols(R, f), cols(M, f), cols(Vg, f), L.index_select(0, f),
                                           o.horizons());
    const auto V_val = trial.visibility(L.index_select(0, v), cols(Vg, v));
    r.validation_images = static_cast<int64_t>(split.validate.size());
    r.validation_sse_geometric = masked_sse(cols(I, v), cols(R, v), cols(Vg, v), cols(M, v));
    r.validation_sse_horizons = masked_sse(cols(I, v), cols(R, v), V_val, cols(M, v));
  }
  r.adopted = r.validation_sse_horizons < (1.0 - o.min_validation_gain()) * r.validation_sse_geometric;
  if (r.adopted) {  // horizons from every training image at every point
    const auto all = torch::arange(n_p, torch::kInt64);
    const auto [I, M, Vg] = photos(all);
    r.horizons = fit_shadow_horizons(I, lit_rendering(c, split, model, all), M, Vg, L, o.horizons());
    r.V = r.horizons.visibility(c.light_dirs, c.obs.V);
    const auto valid = c.obs.M.sum().item<double>();
    r.changed_fraction = valid > 0 ? ((r.V != c.obs.V) & c.obs.M).sum().item<double>() / valid : 0.0;
  }
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return r;
}

nlohmann::json ShadowRefinement::report() const {
  nlohmann::json j = {{"tried", tried}, {"adopted", adopted}, {"seconds", seconds}};
  if (!tried) return j;
  j["method"] = "horizon maps fitted to the training photographs' shadows (den/scene/shadow_horizons.h), kept "
                "where they lower the error of a validation split of the training images";
  j["validation_images"] = validation_images;
  j["validation_points"] = validation_points;
  j["validation_sse_height_field"] = validation_sse_geometric;
  j["validation_sse_horizons"] = validation_sse_horizons;
  j["validation_sse_ratio"] = validation_sse_geometric > 0 ? validation_sse_horizons / validation_sse_geometric : 1.0;
  if (adopted) {
    j["sectors"] = horizons.sectors();
    j["points_changed"] = horizons.points_changed();
    j["observations_changed_fraction"] = changed_fraction;
  }
  return j;
}

void write_shadow_horizons(const std::string& path, const ShadowHorizons& horizons) {
  torch::serialize::OutputArchive archive;
  archive.write("elevation", horizons.elevation);
  archive.write("set", horizons.set.to(torch::kInt64));
  std::ostringstream bytes;
  archive.save_to(bytes);
  write_file_atomically(path, bytes.str());
}

ShadowHorizons read_shadow_horizons(const std::string& path, int64_t n_p) {
  TORCH_CHECK(std::filesystem::exists(path), "den: ", path, " is missing: model.json says the fit's shadows have "
              "horizons (shadow_horizons), and they are saved there");
  ShadowHorizons h;
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(path);
    archive.read("elevation", h.elevation);
    archive.read("set", h.set);
  } catch (const c10::Error& e) {
    TORCH_CHECK(false, "den: ", path, ": not a horizon file (expected a torch archive with the fields 'elevation' "
                "and 'set'): ", e.what_without_backtrace());
  }
  return checked_horizons(std::move(h), n_p, path);
}

ShadowHorizons checked_horizons(ShadowHorizons h, int64_t n_p, const std::string& where) {
  TORCH_CHECK(h.elevation.dim() == 2 && h.elevation.size(0) == n_p && h.elevation.size(1) >= 1 &&
                  h.elevation.scalar_type() == torch::kFloat64,
              "den: ", where, ": field 'elevation' has shape ", h.elevation.sizes(), " and dtype ",
              h.elevation.scalar_type(), "; expected [n_p, sectors] = [", n_p, ", >= 1] float64");
  TORCH_CHECK((h.elevation.abs() <= M_PI).all().item<bool>(), "den: ", where,
              ": field 'elevation' holds values outside [-pi, pi] or NaN (expected horizon elevations in radians)");
  TORCH_CHECK(h.set.defined() && h.set.sizes() == h.elevation.sizes() && !h.set.is_floating_point() &&
                  ((h.set == 0) | (h.set == 1)).all().item<bool>(),
              "den: ", where, ": field 'set' has shape ", h.set.defined() ? h.set.sizes() : torch::IntArrayRef{},
              "; expected ", h.elevation.sizes(), " of 0 and 1 (whether each sector has a horizon)");
  h.set = h.set.to(torch::kBool);
  return h;
}

}  // namespace den
