#pragma once
// Initialisation of B* (paper Sec. 4.3, docs/design.md 5): a per-point diffuse estimate, k-means++ on it in RGB, and
// per cluster an initial NDF table from the cluster's specular residuals with S = 1, excluding grazing samples.
#include <den/data/observation_source.h>
#include <den/data/observations.h>
#include <den/train/distributed/data_parallel.h>

namespace den {

enum class InitMethod { KMeans, Random };

struct InitOptions {
  InitOptions() = default;
  TORCH_ARG(InitMethod, method) = InitMethod::KMeans;
  TORCH_ARG(uint64_t, seed) = 0;
  /// Diffuse estimate: this quantile of a point's observed reflectance (0: the minimum filter; a low
  /// percentile is more robust to noise and shadows).
  TORCH_ARG(double, diffuse_quantile) = 0.1;
  /// Samples with cos(theta_i) or cos(theta_o) below this are left out of the initial tables (paper: 0.2).
  TORCH_ARG(double, min_cosine) = 0.2;
  TORCH_ARG(int64_t, kmeans_iterations) = 30;
  /// A data-parallel fit: `prepared` is this rank's shard; the diffuse estimates of all ranks' points are
  /// gathered for k-means (every rank clusters all of them, identically) and the specular sums are summed over
  /// the ranks, so every rank starts from the B* of one process. Default: one process.
  TORCH_ARG(DataParallel, parallel) = DataParallel();
};

struct InitResult {
  torch::Tensor B;        ///< [n_s + 1, n_c, C]
  torch::Tensor labels;   ///< [n_p] int64: k-means cluster of each point (KMeans), or -1 (this rank's points)
  torch::Tensor diffuse;  ///< [n_p, C]: the per-point k_d estimate (this rank's points)
};

/// Initial B* for n_c bases from the prepared observations (their reflectance, cosines and NDF lookups). f0 is
/// the model's Schlick F0, divided out of the initial tables.
InitResult initialise_basis(const PreparedObservations& prepared, int64_t n_c, double f0,
                            const InitOptions& options);
/// The same from any source (an observation file), read in ranges of 16 Ki points: the specular sums are then
/// formed range by range (float64; the same to rounding).
InitResult initialise_basis(const ObservationSource& source, int64_t n_c, double f0, const InitOptions& options);

/// k-means++ seeding then Lloyd iterations on x [n, d]; deterministic under the generator; a cluster that
/// empties is re-seeded at the point farthest from its centre. Returns labels [n] and centres [k, d].
std::pair<torch::Tensor, torch::Tensor> kmeans(const torch::Tensor& x, int64_t k, int64_t iterations,
                                               at::Generator& gen);

}  // namespace den
