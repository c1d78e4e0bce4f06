// Mitsuba 3's MarginalContinuous2D (include/mitsuba/core/distr_2d.h) in double: construction, parameter
// weights, bilinear evaluation, the continuous sample warp and its inverse. The formulas follow Mitsuba's line
// by line; the departures are noted where they occur (double precision, a guard where Mitsuba would divide
// by zero, and the stable root in `sample`).
#include <den/brdf/rgl_warp.h>

#include <c10/util/Exception.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

namespace den {
namespace {

// Mitsuba's math::find_interval: the largest i in [0, size - 2] with pred(i) true (0 if there is none), for a
// predicate that is true on a prefix of [0, size). Binary search over 1 .. size - 2.
template <class Pred>
int64_t find_interval(int64_t size, const Pred& pred) {
  int64_t first = 1, count = size - 2;
  while (count > 0) {
    const int64_t half = count >> 1, middle = first + half;
    if (pred(middle)) {
      first = middle + 1;
      count -= half + 1;
    } else {
      count = half;
    }
  }
  return std::clamp<int64_t>(first - 1, 0, size - 2);
}

double clamp01(double v) { return std::clamp(v, 0.0, 1.0); }

// The offset t in [0, 1] at which the integral of a density rising linearly from a (t = 0) to b (t = 1)
// reaches `mass`: a t + (b - a) t^2 / 2 = mass. Mitsuba writes the root as (a - sqrt(D)) / (a - b) and, in
// float32, switches to the constant-density root 2 mass / (a + b) when |a - b| < 1e-4 (a + b), an
// approximation (up to ~1e-5 of a patch) that `invert` does not make. The rationalised root
// 2 mass / (a + sqrt(D)) is the same number, stable for every a, b >= 0, so here `sample` inverts `invert`
// exactly. max(0, D): rounding can make the discriminant slightly negative (Mitsuba's safe_sqrt). A zero
// denominator (a = 0 and D = 0: no mass to place) gives t = 0.
double solve_linear_cdf(double a, double b, double mass) {
  const double denominator = a + std::sqrt(std::max(0.0, a * a + 2 * mass * (b - a)));
  return denominator > 0.0 ? 2 * mass / denominator : 0.0;
}

}  // namespace

RglMarginal2D::RglMarginal2D(std::vector<double> data, int64_t nx, int64_t ny, std::vector<std::vector<double>> params,
                             int64_t channels, bool build_cdf)
    : nx_(nx), ny_(ny), channels_(channels), params_(std::move(params)), data_(std::move(data)) {
  TORCH_CHECK(nx >= 2 && ny >= 2, "RglMarginal2D: the table needs at least 2 x 2 nodes, got ", nx, " x ", ny);
  TORCH_CHECK(params_.size() <= 2, "RglMarginal2D: at most 2 parameters, got ", params_.size());
  TORCH_CHECK(channels >= 1 && (!build_cdf || channels == 1), "RglMarginal2D: a table with a CDF has one channel, got ",
              channels);
  int64_t slices = 1;
  param_stride_.assign(params_.size(), 0);
  for (int64_t d = static_cast<int64_t>(params_.size()) - 1; d >= 0; --d) {
    const auto& nodes = params_[d];
    TORCH_CHECK(!nodes.empty(), "RglMarginal2D: parameter ", d, " has no nodes");
    for (size_t k = 1; k < nodes.size(); ++k)
      TORCH_CHECK(nodes[k] > nodes[k - 1], "RglMarginal2D: the nodes of parameter ", d, " must increase");
    param_stride_[d] = slices;
    slices *= static_cast<int64_t>(nodes.size());
  }
  const int64_t n = nx * ny;
  TORCH_CHECK(static_cast<int64_t>(data_.size()) == slices * channels * n, "RglMarginal2D: expected ",
              slices * channels * n, " values, got ", data_.size());
  if (!build_cdf) return;

  conditional_cdf_.assign(slices * n, 0.0);
  marginal_cdf_.assign(slices * ny, 0.0);
  for (int64_t s = 0; s < slices; ++s) {
    double* d = data_.data() + s * n;
    double* cond = conditional_cdf_.data() + s * n;
    double* marg = marginal_cdf_.data() + s * ny;
    // Per row: the trapezoid integral of the linear interpolant along x, in units of one patch.
    for (int64_t y = 0; y < ny; ++y) {
      double sum = 0.0;
      for (int64_t x = 0; x + 1 < nx; ++x) {
        const int64_t i = y * nx + x;
        sum += 0.5 * (d[i] + d[i + 1]);
        cond[i + 1] = sum;
      }
    }
    // Over rows: the trapezoid integral of the row totals.
    double sum = 0.0;
    for (int64_t y = 0; y + 1 < ny; ++y) {
      sum += 0.5 * (cond[(y + 1) * nx - 1] + cond[(y + 2) * nx - 1]);
      marg[y + 1] = sum;
    }
    TORCH_CHECK(sum > 0.0 && std::isfinite(sum), "RglMarginal2D: slice ", s, " has no positive mass (", sum, ")");
    const double normalization = 1.0 / sum;
    for (int64_t i = 0; i < n; ++i) {
      cond[i] *= normalization;
      d[i] *= normalization;
    }
    for (int64_t y = 0; y < ny; ++y) marg[y] *= normalization;
  }
}

RglSliceWeights RglMarginal2D::weights(const double* param) const {
  RglSliceWeights w;
  w.count = 1;
  w.slice[0] = 0;
  w.weight[0] = 1.0;
  for (size_t d = 0; d < params_.size(); ++d) {
    const auto& nodes = params_[d];
    const int64_t size = static_cast<int64_t>(nodes.size());
    if (size == 1) continue;  // a constant parameter: its one node, weight 1
    const double p = param[d];
    const int64_t index = find_interval(size, [&](int64_t i) { return nodes[i] < p; });
    // Mitsuba clamps the weight to [0, 1]: outside the nodes the end node's slice is used as it is.
    const double t = std::clamp((p - nodes[index]) / (nodes[index + 1] - nodes[index]), 0.0, 1.0);
    RglSliceWeights next;
    for (int k = 0; k < w.count; ++k) {
      const std::pair<int64_t, double> corners[2] = {{w.slice[k] + param_stride_[d] * index, w.weight[k] * (1 - t)},
                                                     {w.slice[k] + param_stride_[d] * (index + 1), w.weight[k] * t}};
      for (const auto& [slice, weight] : corners) {
        if (weight == 0.0) continue;  // Mitsuba adds 0 * value; the tables are finite, so this is the same
        next.slice[next.count] = slice;
        next.weight[next.count] = weight;
        ++next.count;
      }
    }
    w = next;
  }
  return w;
}

double RglMarginal2D::lookup(const std::vector<double>& table, int64_t stride, const RglSliceWeights& w,
                             int64_t index) const {
  double v = 0.0;
  for (int k = 0; k < w.count; ++k) v += w.weight[k] * table[w.slice[k] * stride + index];
  return v;
}

double RglMarginal2D::eval(const RglSliceWeights& w, double x, double y, int64_t channel) const {
  // Mitsuba clamps the position into the unit square ("roundoff error"); the table's edge values hold outside.
  x = clamp01(x) * static_cast<double>(nx_ - 1);
  y = clamp01(y) * static_cast<double>(ny_ - 1);
  // The last patch also serves x = 1 (y = 1): min() keeps index + 1 inside the table.
  const int64_t px = std::min<int64_t>(static_cast<int64_t>(x), nx_ - 2);
  const int64_t py = std::min<int64_t>(static_cast<int64_t>(y), ny_ - 2);
  const double wx = x - static_cast<double>(px), wy = y - static_cast<double>(py);
  const int64_t n = nx_ * ny_, stride = channels_ * n, base = channel * n + py * nx_ + px;
  const double v00 = lookup(data_, stride, w, base), v10 = lookup(data_, stride, w, base + 1),
               v01 = lookup(data_, stride, w, base + nx_), v11 = lookup(data_, stride, w, base + nx_ + 1);
  const double v = (1 - wy) * ((1 - wx) * v00 + wx * v10) + wy * ((1 - wx) * v01 + wx * v11);
  return conditional_cdf_.empty() ? v : v * static_cast<double>((nx_ - 1) * (ny_ - 1));
}

std::array<double, 2> RglMarginal2D::sample(const RglSliceWeights& w, double x, double y, double* pdf) const {
  TORCH_CHECK(!conditional_cdf_.empty(), "RglMarginal2D::sample: the table was built without a CDF");
  // As Mitsuba: keep the sample off the exact extrema, where the interval searches would degenerate.
  constexpr double eps = std::numeric_limits<double>::epsilon() / 2;
  x = std::clamp(x, eps, 1.0 - eps);
  y = std::clamp(y, eps, 1.0 - eps);
  const int64_t n = nx_ * ny_;

  // The row first: invert the marginal CDF (quadratic within a row interval: the row totals are linear).
  const int64_t row = find_interval(ny_, [&](int64_t i) { return lookup(marginal_cdf_, ny_, w, i) < y; });
  y -= lookup(marginal_cdf_, ny_, w, row);
  int64_t offset = row * nx_;
  const double r0 = lookup(conditional_cdf_, n, w, offset + nx_ - 1),
               r1 = lookup(conditional_cdf_, n, w, offset + 2 * nx_ - 1);
  y = solve_linear_cdf(r0, r1, y);

  // Then the column, in the conditional CDF interpolated at that y.
  x *= (1 - y) * r0 + y * r1;
  const auto conditional = [&](int64_t i) {
    return (1 - y) * lookup(conditional_cdf_, n, w, offset + i) + y * lookup(conditional_cdf_, n, w, offset + nx_ + i);
  };
  const int64_t col = find_interval(nx_, [&](int64_t i) { return conditional(i) < x; });
  x -= conditional(col);
  offset += col;
  const double v00 = lookup(data_, n, w, offset), v10 = lookup(data_, n, w, offset + 1),
               v01 = lookup(data_, n, w, offset + nx_), v11 = lookup(data_, n, w, offset + nx_ + 1);
  const double c0 = (1 - y) * v00 + y * v01, c1 = (1 - y) * v10 + y * v11;
  x = solve_linear_cdf(c0, c1, x);

  if (pdf != nullptr) *pdf = ((1 - x) * c0 + x * c1) * static_cast<double>((nx_ - 1) * (ny_ - 1));
  return {(static_cast<double>(col) + x) / static_cast<double>(nx_ - 1),
          (static_cast<double>(row) + y) / static_cast<double>(ny_ - 1)};
}

std::array<double, 2> RglMarginal2D::invert(const RglSliceWeights& w, double x, double y, double* pdf) const {
  TORCH_CHECK(!conditional_cdf_.empty(), "RglMarginal2D::invert: the table was built without a CDF");
  // As eval: the position clamped into the unit square, the last patch serving the upper edge.
  x = clamp01(x) * static_cast<double>(nx_ - 1);
  y = clamp01(y) * static_cast<double>(ny_ - 1);
  const int64_t px = std::min<int64_t>(static_cast<int64_t>(x), nx_ - 2);
  const int64_t py = std::min<int64_t>(static_cast<int64_t>(y), ny_ - 2);
  x -= static_cast<double>(px);
  y -= static_cast<double>(py);
  const int64_t n = nx_ * ny_, base = py * nx_ + px;
  const double unwarped_x = (static_cast<double>(px) + x) / static_cast<double>(nx_ - 1);

  // x: the integral of the patch's interpolant from its left edge, plus the CDF up to that edge.
  const double v00 = lookup(data_, n, w, base), v10 = lookup(data_, n, w, base + 1),
               v01 = lookup(data_, n, w, base + nx_), v11 = lookup(data_, n, w, base + nx_ + 1);
  const double c0 = (1 - y) * v00 + y * v01, c1 = (1 - y) * v10 + y * v11;
  if (pdf != nullptr) *pdf = ((1 - x) * c0 + x * c1) * static_cast<double>((nx_ - 1) * (ny_ - 1));
  x *= c0 + 0.5 * x * (c1 - c0);
  x += (1 - y) * lookup(conditional_cdf_, n, w, base) + y * lookup(conditional_cdf_, n, w, base + nx_);

  // Normalised by the row's total at this y. Mitsuba divides by it unguarded; a row without mass would give
  // 0 / 0, and there the input x is returned unwarped instead.
  const int64_t row = py * nx_;
  const double r0 = lookup(conditional_cdf_, n, w, row + nx_ - 1),
               r1 = lookup(conditional_cdf_, n, w, row + 2 * nx_ - 1);
  const double row_mass = (1 - y) * r0 + y * r1;
  x = row_mass > 0.0 ? x / row_mass : unwarped_x;

  // y: the marginal CDF, linear in the row totals within the interval.
  y *= r0 + 0.5 * y * (r1 - r0);
  y += lookup(marginal_cdf_, ny_, w, py);
  return {x, y};
}

}  // namespace den
