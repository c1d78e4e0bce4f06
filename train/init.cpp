#include <den/train/init.h>

#include <den/brdf/fresnel.h>
#include <den/util/checks.h>

#include <ATen/Parallel.h>

#include <algorithm>
#include <functional>
#include <cmath>
#include <vector>

namespace den {

std::pair<torch::Tensor, torch::Tensor> kmeans(const torch::Tensor& x_in, int64_t k, int64_t iterations,
                                               at::Generator& gen) {
  auto x = x_in.to(torch::kFloat64);
  const int64_t n = x.size(0);
  TORCH_CHECK(n >= 1 && k >= 1, "kmeans: need at least one point and one cluster, got n = ", n, ", k = ", k);
  auto centres = torch::zeros({k, x.size(1)}, torch::kFloat64);
  // k-means++: each next centre drawn with probability proportional to the squared distance to the nearest.
  auto first = torch::randint(n, {1}, gen, torch::kInt64).item<int64_t>();
  centres[0].copy_(x[first]);
  auto d2 = (x - centres[0]).pow(2).sum(1);
  for (int64_t c = 1; c < k; ++c) {
    const double total = d2.sum().item<double>();
    int64_t pick;
    if (total <= 0.0) {
      pick = torch::randint(n, {1}, gen, torch::kInt64).item<int64_t>();  // all points coincide with centres
    } else {
      pick = torch::multinomial(d2 / total, 1, false, gen).item<int64_t>();
    }
    centres[c].copy_(x[pick]);
    d2 = torch::minimum(d2, (x - centres[c]).pow(2).sum(1));
  }
  torch::Tensor labels;
  for (int64_t it = 0; it < iterations; ++it) {
    auto dist = torch::cdist(x, centres);  // [n, k]
    labels = dist.argmin(1);
    auto counts = torch::bincount(labels, {}, k).to(torch::kFloat64);
    auto sums = torch::zeros_like(centres).index_add_(0, labels, x);
    auto fresh = sums / counts.clamp_min(1.0).unsqueeze(1);
    // An empty cluster takes the point farthest from its assigned centre, so no basis is left without data.
    auto nearest = dist.gather(1, labels.unsqueeze(1)).squeeze(1);
    for (int64_t c = 0; c < k; ++c) {
      if (counts[c].item<double>() == 0.0) {
        auto far = nearest.argmax().item<int64_t>();
        fresh[c].copy_(x[far]);
        nearest[far] = 0.0;
      }
    }
    const bool converged = torch::allclose(fresh, centres, 0.0, 1e-12);
    centres = fresh;
    if (converged) break;
  }
  labels = torch::cdist(x, centres).argmin(1);
  return {labels, centres};
}

namespace {
/// [n_p, C] float64: per point and channel, the q-quantile of `values` [n_p, m, C] over the point's valid
/// observations (`valid`, bool [n_p, m]) by nearest rank (element round((count - 1) q) of the sorted ones); 0
/// for a point with none. A selection per point, not a sort of the whole tensor.
torch::Tensor low_quantile(const torch::Tensor& values, const torch::Tensor& valid, double q) {
  TORCH_CHECK(values.dim() == 3 && valid.dim() == 2 && valid.size(0) == values.size(0) &&
                  valid.size(1) == values.size(1) && valid.scalar_type() == torch::kBool,
              "low_quantile: values has shape ", values.sizes(), " and valid ", valid.sizes(),
              "; expected [n_p, m, C] and bool [n_p, m]");
  TORCH_CHECK(q >= 0 && q <= 1, "low_quantile: q must be in [0, 1], got ", q);
  const int64_t n_p = values.size(0), m = values.size(1), C = values.size(2);
  auto x = values.contiguous();
  auto ok = valid.contiguous();
  auto out = torch::zeros({n_p, C}, torch::kFloat64);
  AT_DISPATCH_FLOATING_TYPES(x.scalar_type(), "low_quantile", [&] {
    const scalar_t* px = x.data_ptr<scalar_t>();
    const bool* pv = ok.data_ptr<bool>();
    double* po = out.data_ptr<double>();
    at::parallel_for(0, n_p, 256, [&](int64_t begin, int64_t end) {
      std::vector<scalar_t> buffer(static_cast<size_t>(m));
      for (int64_t p = begin; p < end; ++p) {
        for (int64_t c = 0; c < C; ++c) {
          size_t count = 0;
          for (int64_t j = 0; j < m; ++j)
            if (pv[p * m + j]) buffer[count++] = px[(p * m + j) * C + c];
          if (count == 0) continue;  // no valid observation: 0
          // Nearest rank, rounded half to even as torch::round does.
          const auto k = static_cast<size_t>(std::nearbyint(static_cast<double>(count - 1) * q));
          std::nth_element(buffer.begin(), buffer.begin() + k, buffer.begin() + count);
          po[p * C + c] = static_cast<double>(buffer[k]);
        }
      }
    });
  });
  return out;
}

/// Per (cluster, NDF sample), the weighted sums of the specular samples D = 4 (i.n)(o.n) (rho~ - k_d / pi) / F
/// of the valid observations with i.n and o.n at least min_cosine, each split between its two table samples by
/// the NDF lookup's weight: num [n_c n_s, C] and den [n_c n_s], float64. One pass over the observations (per
/// thread block its own sums, added in block order, so the result does not depend on the thread count).
std::pair<torch::Tensor, torch::Tensor> specular_samples(const PreparedObservations& prep, const torch::Tensor& labels,
                                                         const torch::Tensor& centres, double f0, double min_cosine) {
  const auto& bo = prep.terms.options;
  const int64_t n_s = bo.n_s(), n_p = prep.n_p(), m = prep.m(), C = prep.channels(), n_c = centres.size(0);
  const int64_t K = prep.cosines.size(2), slots = n_c * n_s, width = slots * (C + 1);
  constexpr int64_t kBlocks = 64;
  auto partial = torch::zeros({kBlocks, width}, torch::kFloat64);
  auto rho = prep.rho_obs.contiguous(), cosines = prep.cosines.contiguous(), weight = prep.dm_weight.contiguous();
  auto index = prep.terms.h.index.contiguous(), frac = prep.terms.h.weight.contiguous();
  auto schlick = prep.terms.schlick.defined() ? prep.terms.schlick.contiguous() : torch::Tensor();
  auto lab = labels.to(torch::kInt64).contiguous();
  auto kd = (centres.to(torch::kFloat64) / M_PI).contiguous();
  AT_DISPATCH_FLOATING_TYPES(rho.scalar_type(), "specular_samples", [&] {
    const scalar_t* pr = rho.data_ptr<scalar_t>();
    const scalar_t* pc = cosines.data_ptr<scalar_t>();
    const scalar_t* pw = weight.data_ptr<scalar_t>();
    const scalar_t* pf = frac.data_ptr<scalar_t>();
    const scalar_t* ps = schlick.defined() ? schlick.data_ptr<scalar_t>() : nullptr;
    const int64_t* pi = index.data_ptr<int64_t>();
    const int64_t* pl = lab.data_ptr<int64_t>();
    const double* pk = kd.data_ptr<double>();
    double* out = partial.data_ptr<double>();
    const int64_t per_block = (n_p + kBlocks - 1) / kBlocks;
    at::parallel_for(0, kBlocks, 1, [&](int64_t b0, int64_t b1) {
      for (int64_t b = b0; b < b1; ++b) {
        double* num = out + b * width;
        double* den = num + slots * C;
        for (int64_t p = b * per_block; p < std::min(n_p, (b + 1) * per_block); ++p) {
          const int64_t c = pl[p];
          if (c < 0) continue;
          for (int64_t j = 0; j < m; ++j) {
            const int64_t o = p * m + j;
            if (!(pw[o] > 0)) continue;
            const double cos_i = pc[o * K], cos_o = bo.colocated() ? cos_i : static_cast<double>(pc[o * K + 1]);
            if (cos_i < min_cosine || cos_o < min_cosine) continue;
            const double scale = 4.0 * cos_i * cos_o / (ps ? schlick_fresnel(f0, static_cast<double>(ps[o])) : 1.0);
            const double t = pf[o];
            const int64_t k0 = pi[o], k1 = std::min(k0 + 1, n_s - 1);
            const int64_t s0 = c * n_s + k0, s1 = c * n_s + k1;
            for (int64_t x = 0; x < C; ++x) {
              const double spec = (static_cast<double>(pr[o * C + x]) - pk[c * C + x]) * scale;
              num[s0 * C + x] += (1.0 - t) * spec;
              num[s1 * C + x] += t * spec;
            }
            den[s0] += 1.0 - t;
            den[s1] += t;
          }
        }
      }
    });
  });
  auto total = partial.sum(0);
  return {total.narrow(0, 0, slots * C).view({slots, C}), total.narrow(0, slots * C, slots)};
}
}  // namespace

namespace {
/// Points per range when a source is read in ranges (an observation file): 16 Ki points (about 150 MB of
/// rows at 100 images), what bounds the start's memory.
constexpr int64_t kInitRange = int64_t{1} << 14;

/// `f(part)` over the source's points: all at once in memory, else range by range.
void for_each_range(const ObservationSource& source, const std::function<void(const PreparedObservations&, int64_t)>& f) {
  if (const auto* all = source.in_memory()) return f(*all, 0);
  for (int64_t s = 0; s < source.n_p(); s += kInitRange) f(source.range(s, std::min(source.n_p(), s + kInitRange)), s);
}
}  // namespace

InitResult initialise_basis(const PreparedObservations& prep, int64_t n_c, double f0, const InitOptions& options) {
  return initialise_basis(InMemoryObservations(prep), n_c, f0, options);
}

InitResult initialise_basis(const ObservationSource& source, int64_t n_c, double f0, const InitOptions& options) {
  TORCH_CHECK(n_c >= 1, "initialise_basis: n_c must be >= 1, got ", n_c);
  const auto& bo = source.options();
  const int64_t n_s = bo.n_s(), n_p = source.n_p(), C = source.channels();
  const auto dtype = source.dtype();
  auto gen = at::detail::createCPUGenerator(options.seed());
  InitResult r;
  const auto& par = options.parallel();
  const auto& comm = par.communicator;
  // Diffuse: a low quantile of each point's valid reflectance (valid: a meaningful rho~); in a data-parallel
  // fit, every rank's points.
  std::vector<torch::Tensor> parts;
  for_each_range(source, [&](const PreparedObservations& p, int64_t) {
    parts.push_back((low_quantile(p.rho_obs, p.dm_weight > 0, options.diffuse_quantile()) * M_PI).clamp_min(0.0));
  });
  auto diffuse = comm.all_gather_rows(parts.size() == 1 ? parts[0] : torch::cat(parts));  // k_d = pi rho_d
  const int64_t n_all = diffuse.size(0);
  // k-means means are pulled by outliers (a point whose every observation is an artefact: seen only where a
  // bilinear sample mixes in a highlight or a lit neighbour); cap each channel at the points' 99.5th percentile.
  if (n_all >= 200) {
    auto cap = std::get<0>(diffuse.sort(0)).select(0, static_cast<int64_t>(0.995 * static_cast<double>(n_all - 1)));
    diffuse = torch::minimum(diffuse, cap.unsqueeze(0));
  }
  const int64_t first_point = par.distributed() ? par.shard.begin : 0;
  r.diffuse = diffuse.narrow(0, first_point, n_p);

  auto B = torch::zeros({n_s + 1, n_c, C}, torch::kFloat64);
  if (options.method() == InitMethod::Random) {
    // RDEN: random tables and albedos of the data's scale.
    const double kd_scale = diffuse.mean().item<double>() + 1e-3;
    B.narrow(0, 0, n_s).copy_(torch::rand({n_s, n_c, C}, gen, torch::dtype(torch::kFloat64)));
    B[n_s].copy_(torch::rand({n_c, C}, gen, torch::dtype(torch::kFloat64)) * 2 * kd_scale);
    r.labels = torch::full({n_p}, -1, torch::kInt64);
    r.B = B.to(dtype);
    return r;
  }
  auto km = kmeans(diffuse, n_c, options.kmeans_iterations(), gen);
  r.labels = km.first.narrow(0, first_point, n_p);
  B[n_s].copy_(km.second.clamp_min(0.0));

  // Specular samples with S = 1: D = 4 (i.n)(o.n) (rho~ - k_d / pi) / F, binned by the NDF lookup.
  auto num = torch::zeros({n_c * n_s, C}, torch::kFloat64), den = torch::zeros({n_c * n_s}, torch::kFloat64);
  for_each_range(source, [&](const PreparedObservations& p, int64_t first) {
    auto [n, d] = specular_samples(p, r.labels.narrow(0, first, p.n_p()), km.second, f0, options.min_cosine());
    num += n;
    den += d;
  });
  comm.sum(num);  // the sums of all ranks' points
  comm.sum(den);
  auto table = (num / den.clamp_min(1e-12).unsqueeze(1)).view({n_c, n_s, C});
  auto seen = (den > 1e-9).view({n_c, n_s});
  // Samples no observation reached: below the first seen sample take its value (near theta_h = 0 the lobe is
  // flat); past the last seen one halve per sample (the lobe falls off where the capture has no data).
  auto seen_acc = seen.accessor<bool, 2>();
  for (int64_t c = 0; c < n_c; ++c) {
    int64_t first = -1;
    for (int64_t k = 0; k < n_s && first < 0; ++k)
      if (seen_acc[c][k]) first = k;
    if (first < 0) {
      table[c].zero_();  // a cluster without usable specular samples starts diffuse
      continue;
    }
    for (int64_t k = 0; k < first; ++k) table[c][k].copy_(table[c][first]);
    for (int64_t k = first + 1; k < n_s; ++k)
      if (!seen_acc[c][k]) table[c][k].copy_(table[c][k - 1] * 0.5);
  }
  B.narrow(0, 0, n_s).copy_(table.permute({1, 0, 2}).clamp_min(0.0));
  r.B = B.to(dtype);
  return r;
}

}  // namespace den
