#include <den/train/app/metric_sums.h>

#include <den/util/checks.h>

#include <ATen/Parallel.h>

#include <algorithm>

namespace den {
namespace {

/// The sums of images [j0, j1), each over every point in the points' order: so each image's sum, and the totals
/// added image by image, are the same at any thread count.
template <typename scalar_t>
void add_images(const scalar_t* r, const scalar_t* t, const bool* M, int64_t n_p, int64_t m, int64_t C, int64_t j0,
                int64_t j1, double* sse, int64_t* valid, double* dark_sse, int64_t* dark) {
  const double inv_c = 1.0 / static_cast<double>(C);
  for (int64_t p = 0; p < n_p; ++p)
    for (int64_t j = j0; j < j1; ++j) {
      const int64_t o = p * m + j;
      double e = 0, lum_r = 0, lum_i = 0;
      for (int64_t c = 0; c < C; ++c) {
        const double rv = r[o * C + c], tv = t[o * C + c], d = rv - tv;
        e += d * d;
        lum_r += rv;
        lum_i += tv;
      }
      sse[j] += e;
      if (!M[o]) continue;
      ++valid[j];
      if (lum_r * inv_c > 0.02 && lum_i * inv_c < 0.25 * (lum_r * inv_c)) {  // far darker than rendered: a shadow?
        dark_sse[j] += e;
        ++dark[j];
      }
    }
}

}  // namespace

double MetricSums::mse(int64_t channels) const {
  return sse / static_cast<double>(std::max<int64_t>(1, n_valid * channels));
}

double MetricSums::image_mse(size_t k, int64_t channels) const {
  const double count = static_cast<double>(image_valid[k] * channels);
  return count > 0 ? image_sse[k] / count : 0.0;
}

MetricSums metric_sums(const torch::Tensor& rendered, const PreparedObservations& obs) {
  check_shape(rendered, "rendered", {obs.n_p(), obs.m(), obs.channels()}, "[n_p, m, C] like the observations");
  check_same_dtype(rendered, "rendered", obs.target, "the observations' target");
  const auto r = rendered.contiguous(), t = obs.target.contiguous(), M = obs.mask.contiguous();
  const int64_t n_p = obs.n_p(), m = obs.m(), C = obs.channels();
  MetricSums s;
  s.image_sse.assign(static_cast<size_t>(m), 0.0);
  s.image_valid.assign(static_cast<size_t>(m), 0);
  std::vector<double> dark_sse(static_cast<size_t>(m), 0.0);
  std::vector<int64_t> dark(static_cast<size_t>(m), 0);
  AT_DISPATCH_FLOATING_TYPES(r.scalar_type(), "metric_sums", [&] {
    const scalar_t *rp = r.data_ptr<scalar_t>(), *tp = t.data_ptr<scalar_t>();
    const bool* Mp = M.data_ptr<bool>();
    // The threads split the images (each reads its columns of every row).
    at::parallel_for(0, m, 1, [&](int64_t j0, int64_t j1) {
      add_images(rp, tp, Mp, n_p, m, C, j0, j1, s.image_sse.data(), s.image_valid.data(), dark_sse.data(), dark.data());
    });
  });
  for (int64_t j = 0; j < m; ++j) {
    s.sse += s.image_sse[j];
    s.n_valid += s.image_valid[j];
    s.dark_sse += dark_sse[j];
    s.n_dark += dark[j];
  }
  return s;
}

}  // namespace den
