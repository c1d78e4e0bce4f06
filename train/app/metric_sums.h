#pragma once
// The sums behind den fit's and den eval's metrics (train/app/metrics.h), in one pass over a rendering and its
// observations: the squared error over every value, per image, and over the shadow-like observations, summed in
// float64, each image over the points in their order and the totals image by image, so the same at any thread
// count (as tensor expressions they would be eight passes over [n_p, m, C]).
#include <den/data/observations.h>

#include <vector>

namespace den {

struct MetricSums {
  double sse = 0;                   ///< sum over every value of (I^ - I)^2 (masked values are 0 in both)
  int64_t n_valid = 0;              ///< valid observations (M)
  double dark_sse = 0;              ///< the same sum over the shadow-like observations only
  int64_t n_dark = 0;               ///< shadow-like observations: valid, mean(I^) > 0.02 and mean(I) < mean(I^) / 4
  std::vector<double> image_sse;    ///< [m] the sum of each image
  std::vector<int64_t> image_valid; ///< [m] valid observations of each image

  /// Eq. 10's MSE over every valid value (C `channels` per observation; 0 valid counts as 1).
  double mse(int64_t channels) const;
  /// The MSE of image k (0 if it has no valid observation).
  double image_mse(size_t k, int64_t channels) const;
};

/// `rendered` [n_p, m, C] in obs's dtype (obs.target's shape).
MetricSums metric_sums(const torch::Tensor& rendered, const PreparedObservations& obs);

}  // namespace den
