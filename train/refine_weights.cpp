#include <den/train/refine_weights.h>

#include <den/train/validation_split.h>

#include <den/brdf/microfacet.h>
#include <den/modules/basis_normal_equations.h>
#include <den/solve/nonnegative_qp.h>

#include <chrono>
#include <cmath>

namespace den {
namespace {
constexpr int64_t kRefineChunk = 1024;  // points per chunk of the pass over every point: how often the budget is checked

/// ||R z - I||^2 summed over the points of `ne` (one point per row), for z [n_p, n_c].
double sse_of(const BasisNormalEquations& ne, const torch::Tensor& z) {
  auto zHz = torch::einsum("pc,pcd,pd->p", {z, ne.H, z});
  return (zHz - 2 * (ne.g * z).sum(1) + ne.c).sum().item<double>();
}

/// The normal equations of the fitting columns, of the validation columns (`validation_columns` [m], 1 where
/// validating) and of all of them, for every point of `train`; undefined validation_columns: `all` alone.
struct ColumnSplit {
  BasisNormalEquations fit, validation, all;
};

ColumnSplit normal_equations(const PreparedObservations& train, const TabulatedSvbrdf& model,
                             const torch::Tensor& validation_columns) {
  auto ne = basis_normal_equations(model, train, validation_columns);
  if (!validation_columns.defined()) return {{}, {}, ne.all};
  const auto& all = ne.all;
  const auto& val = ne.validation;
  return {{all.H - val.H, all.g - val.g, all.c - val.c}, val, all};
}

/// argmin of ||R z - I||^2 + lambda s ||z - z0||^2, s = trace(H) / n_c per point, over the simplex or, with
/// free_scale, over z >= 0. x0: the active-set solver's warm start.
torch::Tensor solve_ridge(const BasisNormalEquations& ne, const torch::Tensor& z0, double lambda, bool free_scale,
                          const torch::Tensor& x0) {
  const int64_t n_c = z0.size(1);
  auto s = (lambda * ne.H.diagonal(0, 1, 2).sum(1) / static_cast<double>(n_c)).view({-1, 1});  // [n_p, 1]
  auto H = ne.H + s.unsqueeze(2) * torch::eye(n_c, ne.H.options()).unsqueeze(0);
  auto g = ne.g + s * z0;
  return solve_nonnegative_qp(H, g, free_scale ? NonnegativeQp::Bounds : NonnegativeQp::Simplex, x0).x;
}
/// The chosen ridge (out.ridge) for every point of `train` from every training image, chunk by chunk; with a
/// budget (options.seconds() from `start`), the chunks stop where the next would end past it (its time taken as
/// the slowest chunk's so far, with a margin of a fifth) and the points not reached keep z0: each point's
/// weights are their own least squares, so the ridge chosen on the sample applies to any subset of them.
/// Sets out.z, points_refined, full_pass_s and the sums of squares (train_mse_start, train_mse: not yet divided,
/// -1 when the pass did not reach every point).
void refine_every_point(const PreparedObservations& train, const TabulatedSvbrdf& model, const torch::Tensor& z0,
                        const RefineWeightsOptions& options, std::chrono::steady_clock::time_point start,
                        WeightRefinement& out) {
  using clock = std::chrono::steady_clock;
  auto since = [](clock::time_point t) { return std::chrono::duration<double>(clock::now() - t).count(); };
  const auto pass_start = clock::now();
  const int64_t n_p = train.n_p();
  std::vector<torch::Tensor> parts;
  double sse_start = 0, sse = 0, slowest = 0;
  int64_t s = 0;
  for (; s < n_p; s += kRefineChunk) {
    if (options.seconds() > 0 && since(start) + 1.2 * slowest > options.seconds()) break;
    const auto chunk_start = clock::now();
    const auto idx = torch::arange(s, std::min(n_p, s + kRefineChunk), torch::kInt64);
    const auto ne = normal_equations(train.select(idx), model, torch::Tensor()).all;
    const auto zc = z0.index_select(0, idx);
    const auto z = solve_ridge(ne, zc, out.ridge, out.free_scale, zc);
    sse_start += sse_of(ne, zc);
    sse += sse_of(ne, z);
    parts.push_back(z);
    slowest = std::max(slowest, since(chunk_start));
  }
  out.points_refined = std::min(s, n_p);
  if (s < n_p) parts.push_back(z0.narrow(0, s, n_p - s));
  out.z = torch::cat(parts);
  const bool every = out.points_refined == n_p;
  out.train_mse_start = every ? sse_start : -1;
  out.train_mse = every ? sse : -1;
  if (!every) out.why = "the budget ended the pass over every point: " + std::to_string(out.points_refined) + " of " +
                        std::to_string(n_p) + " refined, the others keep the fit's weights";
  out.full_pass_s = since(pass_start);
}
}  // namespace

nlohmann::json WeightRefinement::report(const std::vector<double>& ridges) const {
  nlohmann::json j;
  j["what"] = "each point's blend weights solved exactly under the fit's bases, on the simplex or free in scale "
              "(z >= 0), a ridge towards the fit's own weights; the strength and the constraint chosen by a "
              "validation split of the training images";
  j["adopted"] = adopted;
  j["ridge"] = adopted ? nlohmann::json(ridge) : nlohmann::json(nullptr);
  j["free_scale"] = free_scale;
  j["validation_images"] = validation_images;
  j["validation_points"] = validation_points;
  j["validation_sse_start"] = validation_sse_start;
  nlohmann::json tried = nlohmann::json::array();
  for (size_t k = 0; k < ridges.size() && k < validation_sse.size(); ++k)
    tried.push_back({{"ridge", ridges[k]}, {"free_scale", false}, {"validation_sse", validation_sse[k]}});
  for (size_t k = 0; k < ridges.size() && k < validation_sse_free_scale.size(); ++k)
    tried.push_back({{"ridge", ridges[k]}, {"free_scale", true}, {"validation_sse", validation_sse_free_scale[k]}});
  j["tried"] = tried;
  j["train_mse_start"] = train_mse_start >= 0 ? nlohmann::json(train_mse_start) : nlohmann::json(nullptr);
  j["train_mse"] = train_mse >= 0 ? nlohmann::json(train_mse) : nlohmann::json(nullptr);
  if (!why.empty()) j["why"] = why;
  j["points_refined"] = points_refined;
  if (full_pass_s >= 0) j["full_pass_seconds"] = full_pass_s;
  j["seconds"] = seconds;
  return j;
}

WeightRefinement refine_weights(const PreparedObservations& train, const TabulatedSvbrdf& model,
                                const torch::Tensor& z0, const RefineWeightsOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  const int64_t every = options.validation_every();
  TORCH_CHECK(every >= 2, "refine_weights: validation_every must be at least 2, got ", every);
  TORCH_CHECK(std::isfinite(options.seconds()) && options.seconds() >= 0,
              "refine_weights: seconds must be finite and >= 0, got ", options.seconds());
  TORCH_CHECK(z0.dim() == 2 && z0.size(0) == train.n_p() && z0.size(1) == model.n_c(), "refine_weights: z0 must ",
              "be [n_p, n_c] = [", train.n_p(), ", ", model.n_c(), "], got ", z0.sizes());
  for (double r : options.ridges())
    TORCH_CHECK(std::isfinite(r) && r >= 0, "refine_weights: every ridge must be finite and >= 0, got ", r);
  WeightRefinement out;
  out.z = z0;
  const int64_t m = train.m();
  if (train.n_p() == 0 || m < 2 * every || options.ridges().empty()) return out;

  auto val_cols = torch::zeros({m}, torch::kFloat64);
  for (int64_t k : validation_split(m, every).validate) val_cols[k] = 1.0;
  out.validation_images = val_cols.sum().item<int64_t>();
  const auto z_start = z0.to(torch::kFloat64);
  const double n_values = std::max<int64_t>(1, train.n_values());

  // Each ridge's weights from the fitting columns, scored on the validation columns, on evenly spaced points:
  // a decision that costs a fraction of the refinement where it is not adopted.
  const int64_t n_p = train.n_p(), stride = options.validation_points() > 0
                                                 ? std::max<int64_t>(1, n_p / options.validation_points()) : 1;
  const auto rows = torch::arange(0, n_p, stride, torch::kInt64);
  const auto sample = normal_equations(stride == 1 ? train : train.select(rows), model, val_cols);
  const auto z_rows = stride == 1 ? z_start : z_start.index_select(0, rows);
  out.validation_points = rows.size(0);
  out.validation_sse_start = sse_of(sample.validation, z_rows);
  double best = out.validation_sse_start;
  for (const bool free_scale : {false, true}) {
    if (free_scale && !options.free_scale()) break;
    torch::Tensor warm = z_rows;
    for (double lambda : options.ridges()) {  // each solve starts from the previous ridge's weights
      warm = solve_ridge(sample.fit, z_rows, lambda, free_scale, warm);
      const double sse = sse_of(sample.validation, warm);
      (free_scale ? out.validation_sse_free_scale : out.validation_sse).push_back(sse);
      if (sse < best) {  // (strictly: at a tie the simplex, tried first, stays)
        best = sse;
        out.ridge = lambda;
        out.free_scale = free_scale;
      }
    }
  }
  out.adopted = out.ridge >= 0 && best < (1.0 - options.min_validation_gain()) * out.validation_sse_start;
  if (!out.adopted) {
    out.ridge = -1;
    out.free_scale = false;
    out.train_mse_start = out.train_mse = -1;  // not measured: nothing changed
  } else if (stride == 1) {  // the chosen ridge from every training image: the sample is every point
    const auto z = solve_ridge(sample.all, z_start, out.ridge, out.free_scale, z_start);
    out.points_refined = n_p;
    out.train_mse_start = sse_of(sample.all, z_start) / n_values;
    out.train_mse = sse_of(sample.all, z) / n_values;
    out.z = z.to(z0.scalar_type());
  } else {
    refine_every_point(train, model, z_start, options, start, out);
    if (out.points_refined == 0) {  // the budget left no time for a chunk: nothing changed
      out.adopted = false;
      out.ridge = -1;
      out.free_scale = false;
      out.why = "no time for the pass over every point";
      out.z = z0;
    } else {
      if (out.train_mse >= 0) {
        out.train_mse_start /= n_values;
        out.train_mse /= n_values;
      }
      out.z = out.z.to(z0.scalar_type());
    }
  }
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace den
