#include <den/train/init.h>

#include <den/util/checks.h>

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

InitResult initialise_basis(const PreparedObservations& prep, int64_t n_c, double f0,
                            const InitOptions& options) {
  TORCH_CHECK(n_c >= 1, "initialise_basis: n_c must be >= 1, got ", n_c);
  const auto& bo = prep.terms.options;
  const int64_t n_s = bo.n_s(), n_p = prep.n_p(), C = prep.channels();
  const auto dtype = prep.target.scalar_type();
  auto gen = at::detail::createCPUGenerator(options.seed());
  InitResult r;
  auto rho = prep.rho_obs.to(torch::kFloat64);                    // [n_p, m, C]
  auto valid = (prep.dm_weight > 0);                              // observations with a meaningful rho~
  // Diffuse: a low quantile of each point's valid reflectance (invalid ones pushed above every valid value).
  const auto& for_diffuse = valid;
  auto big = torch::full_like(rho, std::numeric_limits<double>::max());
  auto masked = torch::where(for_diffuse.unsqueeze(-1), rho, big);
  auto sorted = std::get<0>(masked.sort(1));
  auto count = for_diffuse.sum(1);                                // [n_p]
  auto q_index = (count.to(torch::kFloat64) - 1).clamp_min(0) * options.diffuse_quantile();
  auto idx = q_index.round().to(torch::kInt64).view({n_p, 1, 1}).expand({n_p, 1, C});
  auto low = sorted.gather(1, idx).squeeze(1);
  low = torch::where(count.unsqueeze(1) > 0, low, torch::zeros_like(low));
  r.diffuse = (low * M_PI).clamp_min(0.0);                          // k_d = pi rho_d
  // k-means means are pulled by outliers (a point whose every observation is an artefact: seen only where a
  // bilinear sample mixes in a highlight or a lit neighbour); cap each channel at the points' 99.5th percentile.
  if (n_p >= 200) {
    auto cap = std::get<0>(r.diffuse.sort(0)).select(0, static_cast<int64_t>(0.995 * static_cast<double>(n_p - 1)));
    r.diffuse = torch::minimum(r.diffuse, cap.unsqueeze(0));
  }

  auto B = torch::zeros({n_s + 1, n_c, C}, torch::kFloat64);
  if (options.method() == InitMethod::Random) {
    // RDEN: random tables and albedos of the data's scale.
    const double kd_scale = r.diffuse.mean().item<double>() + 1e-3;
    B.narrow(0, 0, n_s).copy_(torch::rand({n_s, n_c, C}, gen, torch::dtype(torch::kFloat64)));
    B[n_s].copy_(torch::rand({n_c, C}, gen, torch::dtype(torch::kFloat64)) * 2 * kd_scale);
    r.labels = torch::full({n_p}, -1, torch::kInt64);
    r.B = B.to(dtype);
    return r;
  }
  auto km = kmeans(r.diffuse, n_c, options.kmeans_iterations(), gen);
  r.labels = km.first;
  B[n_s].copy_(km.second.clamp_min(0.0));

  // Specular samples with S = 1: D = 4 (i.n)(o.n) (rho~ - k_d / pi) / F, binned by the NDF lookup.
  auto P = prep.cosines.to(torch::kFloat64);
  auto cos_i = P.select(2, 0);
  auto cos_o = bo.colocated() ? cos_i : P.select(2, 1);
  auto use = valid & (cos_i >= options.min_cosine()) & (cos_o >= options.min_cosine());
  auto kd_pt = km.second.index_select(0, r.labels);                // [n_p, C]
  auto spec = (rho - kd_pt.unsqueeze(1) / M_PI) * (4.0 * cos_i * cos_o).unsqueeze(-1);
  if (prep.terms.schlick.defined()) {
    auto F = f0 + (1.0 - f0) * prep.terms.schlick.to(torch::kFloat64);
    spec = spec / F.unsqueeze(-1);
  }
  auto w = prep.terms.h.weight.to(torch::kFloat64);
  auto k0 = prep.terms.h.index;
  auto k1 = (k0 + 1).clamp_max(n_s - 1);
  auto label_obs = r.labels.view({n_p, 1}).expand_as(k0);
  auto usef = use.to(torch::kFloat64);
  // Accumulate per (cluster, sample) a weighted mean of the samples.
  auto num = torch::zeros({n_c * n_s, C}, torch::kFloat64);
  auto den = torch::zeros({n_c * n_s}, torch::kFloat64);
  for (int side = 0; side < 2; ++side) {
    auto kk = side == 0 ? k0 : k1;
    auto ww = (side == 0 ? 1.0 - w : w) * usef;
    auto slot = (label_obs * n_s + kk).reshape({-1});
    num.index_add_(0, slot, (spec * ww.unsqueeze(-1)).reshape({-1, C}));
    den.index_add_(0, slot, ww.reshape({-1}));
  }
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
