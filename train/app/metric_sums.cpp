#include <den/train/app/metric_sums.h>

#include <den/util/checks.h>

#include <ATen/Parallel.h>

#include <map>
#include <mutex>

namespace den {
namespace {

template <typename scalar_t>
void add_points(const scalar_t* r, const scalar_t* t, const bool* M, int64_t m, int64_t C, int64_t begin,
                int64_t end, MetricSums& s) {
  const double inv_c = 1.0 / static_cast<double>(C);
  for (int64_t p = begin; p < end; ++p)
    for (int64_t j = 0; j < m; ++j) {
      const int64_t o = p * m + j;
      double sse = 0, lum_r = 0, lum_i = 0;
      for (int64_t c = 0; c < C; ++c) {
        const double rv = r[o * C + c], tv = t[o * C + c], d = rv - tv;
        sse += d * d;
        lum_r += rv;
        lum_i += tv;
      }
      lum_r *= inv_c, lum_i *= inv_c;
      s.sse += sse;
      s.image_sse[j] += sse;
      if (!M[o]) continue;
      ++s.n_valid;
      ++s.image_valid[j];
      if (lum_r > 0.02 && lum_i < 0.25 * lum_r) {  // far darker than rendered: like a cast shadow
        s.dark_sse += sse;
        ++s.n_dark;
      }
    }
}

void merge(MetricSums& into, const MetricSums& s) {
  into.sse += s.sse;
  into.n_valid += s.n_valid;
  into.dark_sse += s.dark_sse;
  into.n_dark += s.n_dark;
  for (size_t j = 0; j < s.image_sse.size(); ++j) {
    into.image_sse[j] += s.image_sse[j];
    into.image_valid[j] += s.image_valid[j];
  }
}

MetricSums empty_sums(int64_t m) {
  MetricSums s;
  s.image_sse.assign(static_cast<size_t>(m), 0.0);
  s.image_valid.assign(static_cast<size_t>(m), 0);
  return s;
}

}  // namespace

MetricSums metric_sums(const torch::Tensor& rendered, const PreparedObservations& obs) {
  check_shape(rendered, "rendered", {obs.n_p(), obs.m(), obs.channels()}, "[n_p, m, C] like the observations");
  check_same_dtype(rendered, "rendered", obs.target, "the observations' target");
  const auto r = rendered.contiguous(), t = obs.target.contiguous(), M = obs.mask.contiguous();
  const int64_t m = obs.m(), C = obs.channels();
  std::map<int64_t, MetricSums> parts;  // by first point: merged in that order, so the sums are reproducible
  std::mutex lock;
  AT_DISPATCH_FLOATING_TYPES(r.scalar_type(), "metric_sums", [&] {
    const scalar_t *rp = r.data_ptr<scalar_t>(), *tp = t.data_ptr<scalar_t>();
    const bool* Mp = M.data_ptr<bool>();
    // ~256 points a task: a task's [m] sums are merged once, so tasks are few and large.
    at::parallel_for(0, obs.n_p(), 256, [&](int64_t begin, int64_t end) {
      auto s = empty_sums(m);
      add_points(rp, tp, Mp, m, C, begin, end, s);
      std::lock_guard<std::mutex> g(lock);
      parts.emplace(begin, std::move(s));
    });
  });
  auto total = empty_sums(m);
  for (const auto& [begin, s] : parts) merge(total, s);
  return total;
}

}  // namespace den
