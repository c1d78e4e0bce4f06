#pragma once
// The conditional 2D interpolant and warp behind the measured RGL BRDFs: Mitsuba 3's
// `MarginalContinuous2D` (include/mitsuba/core/distr_2d.h, Marginal2D<Float, Dim, true>), in double.
//
// A table of nx x ny nodes over the unit square ([0, 1]^2, node (i, j) at (i / (nx - 1), j / (ny - 1)), x
// fastest in memory) is interpolated bilinearly. It may depend on parameters (the RGL files: phi_i, theta_i),
// tabulated at node values; between those nodes the tables, and the CDFs built from them, are interpolated
// linearly. With a CDF, each slice is a density normalised to integrate to 1, and `sample` / `invert` map the
// unit square onto it and back (the continuous marginal-then-conditional inversion: rows by y first, then x).
// Several channels may share one slice (the `rgb` field: [phi_i, theta_i, 3, ny, nx]).
#include <array>
#include <cstdint>
#include <vector>

namespace den {

/// The up to four parameter slices a lookup blends and their weights (zero-weight corners dropped).
struct RglSliceWeights {
  int count = 0;
  std::array<int64_t, 4> slice{};
  std::array<double, 4> weight{};
};

class RglMarginal2D {
 public:
  RglMarginal2D() = default;

  /// `data` holds [slices, channels, ny, nx] values, slices ordered like the parameters (the first parameter
  /// outermost), `params[d]` the ascending node values of parameter d (at most 2 parameters; a parameter with
  /// one node is constant). `build_cdf`: normalise each slice to a density and build its marginal and
  /// conditional CDFs (channels must be 1); otherwise `eval` returns the raw interpolated values.
  RglMarginal2D(std::vector<double> data, int64_t nx, int64_t ny, std::vector<std::vector<double>> params,
                int64_t channels, bool build_cdf);

  /// Slices and weights for a parameter vector (params.size() values, in order). A parameter outside its nodes
  /// is held at the nearest end node (Mitsuba clamps the weight to [0, 1]).
  RglSliceWeights weights(const double* param) const;

  /// The interpolated value at (x, y) in [0, 1]^2 (clamped into it) of one channel; with a CDF, the density.
  double eval(const RglSliceWeights& w, double x, double y, int64_t channel = 0) const;

  /// Warp a uniform sample (x, y) in [0, 1]^2 to a point distributed as the density (needs the CDF). `pdf`, if
  /// given, receives the density there.
  std::array<double, 2> sample(const RglSliceWeights& w, double x, double y, double* pdf = nullptr) const;

  /// The inverse of `sample`: the point of the density's domain -> the uniform sample (needs the CDF).
  std::array<double, 2> invert(const RglSliceWeights& w, double x, double y, double* pdf = nullptr) const;

  int64_t nx() const { return nx_; }
  int64_t ny() const { return ny_; }
  int64_t channels() const { return channels_; }
  int64_t dimension() const { return static_cast<int64_t>(params_.size()); }

 private:
  // Blend of table[slice * stride + index] over the slices of w.
  double lookup(const std::vector<double>& table, int64_t stride, const RglSliceWeights& w, int64_t index) const;

  int64_t nx_ = 0, ny_ = 0, channels_ = 1;
  std::vector<std::vector<double>> params_;
  std::vector<int64_t> param_stride_;  // slices between neighbouring nodes of each parameter
  std::vector<double> data_, marginal_cdf_, conditional_cdf_;
};

}  // namespace den
