#include <den/modules/gradcheck.h>

#include <den/brdf/microfacet.h>
#include <den/util/finite_difference.h>
#include <den/modules/distance_measure_function.h>
#include <den/modules/reprojection_function.h>

#include <algorithm>

namespace den {
namespace {
struct Prepared {
  PreparedObservations obs;
  TabulatedSvbrdf model;  // over the unperturbed B*: its S is what the Eq. 11 forward holds fixed
  torch::Tensor B, z;
};

Prepared prepare_case(const LayerCase& c) {
  Observations o{c.obs.I.to(torch::kFloat64), c.obs.P.to(torch::kFloat64), c.obs.L.to(torch::kFloat64), c.obs.M};
  Prepared p;
  p.obs = prepare(o, c.brdf, c.name);
  p.B = c.B.to(torch::kFloat64).contiguous().clone();
  p.z = c.z.to(torch::kFloat64).contiguous().clone();
  p.model = TabulatedSvbrdf(p.B.clone(), c.f0.to(torch::kFloat64), c.brdf, c.name + ": B");
  return p;
}

// Gradients of sum(R * f(z, B)) by autograd, for whichever of z and B `f` uses.
std::pair<torch::Tensor, torch::Tensor> grads_of(const std::function<torch::Tensor(const torch::Tensor&,
                                                                                   const torch::Tensor&)>& f,
                                                 const Prepared& p, const torch::Tensor& R, bool with_z) {
  auto z = p.z.clone().requires_grad_(with_z);
  auto B = p.B.clone().requires_grad_(true);
  (f(z, B) * R).sum().backward();
  return {with_z ? z.grad() : torch::Tensor(), B.grad()};
}

double norm_gap(const torch::Tensor& a, const torch::Tensor& b) {
  const double nb = b.norm().item<double>();
  const double d = (a - b).norm().item<double>();
  return nb > 0 ? d / nb : d;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}
}  // namespace

LayerCaseResult check_reprojection(const LayerCase& c, const GradcheckOptions& options,
                                   const ReprojectionLayer& layer) {
  auto p = prepare_case(c);
  auto gen = at::detail::createCPUGenerator(options.seed());
  auto R = torch::randn(p.obs.target.sizes(), gen, torch::dtype(torch::kFloat64));
  const auto& terms = p.obs.terms;
  // The explicit backward; autograd through the reference with S held (the Eq. 11 forward); autograd through S.
  auto manual = [&](const torch::Tensor& z, const torch::Tensor& B) {
    return layer ? layer(z, B, p.model, p.obs) : reprojection(z, B, p.model, p.obs);
  };
  auto held = [&](const torch::Tensor& z, const torch::Tensor& B) {
    return render(z, eval_bases(B, p.model, terms, ShadowMode::Held), p.obs.radiance);
  };
  auto exact = [&](const torch::Tensor& z, const torch::Tensor& B) {
    return render(z, eval_bases(B, p.model, terms, ShadowMode::Exact), p.obs.radiance);
  };
  const auto& reference = held;
  auto g_manual = grads_of(manual, p, R, true);
  auto g_ref = grads_of(reference, p, R, true);
  auto g_exact = grads_of(exact, p, R, true);
  auto value = [&](auto f) { return [&, f] { return (f(p.z, p.B) * R).sum().template item<double>(); }; };
  auto fd_z = central_difference(value(held), p.z, options.eps_linear());
  auto fd_B = central_difference(value(held), p.B, options.eps_linear());
  auto fd_exact_B = richardson_difference(value(exact), p.B, options.eps_exact());
  LayerCaseResult r;
  r.case_name = c.name;
  r.rel_err_autograd = std::max(max_relative_error(g_manual.first, g_ref.first),
                                max_relative_error(g_manual.second, g_ref.second));
  r.rel_err_fd = std::max(max_relative_error(g_manual.first, fd_z), max_relative_error(g_manual.second, fd_B));
  r.rel_err_exact_fd = max_relative_error(g_exact.second, fd_exact_B);
  r.exact_fd_resolvable = c.exact_fd_resolvable;
  r.eq11_vs_exact = max_relative_error(g_manual.second, g_exact.second);
  r.eq11_vs_exact_norm = norm_gap(g_manual.second, g_exact.second);
  return r;
}

LayerCaseResult check_distance_measure(const LayerCase& c, const GradcheckOptions& options) {
  auto p = prepare_case(c);
  auto gen = at::detail::createCPUGenerator(options.seed() + 1);
  auto R = torch::randn({p.obs.n_p(), p.B.size(1)}, gen, torch::dtype(torch::kFloat64));
  const auto& o = p.obs;
  auto manual = [&](const torch::Tensor&, const torch::Tensor& B) { return distance_measure_layer(B, p.model, o); };
  auto held = [&](const torch::Tensor&, const torch::Tensor& B) {
    return distance_measure(eval_bases(B, p.model, o.terms, ShadowMode::Held), o.rho_obs, o.dm_weight);
  };
  auto exact = [&](const torch::Tensor&, const torch::Tensor& B) {
    return distance_measure(eval_bases(B, p.model, o.terms, ShadowMode::Exact), o.rho_obs, o.dm_weight);
  };
  const auto& reference = held;
  auto g_manual = grads_of(manual, p, R, false).second;
  auto g_ref = grads_of(reference, p, R, false).second;
  auto g_exact = grads_of(exact, p, R, false).second;
  auto value = [&](auto f) { return [&, f] { return (f(p.z, p.B) * R).sum().template item<double>(); }; };
  LayerCaseResult r;
  r.case_name = c.name;
  r.rel_err_autograd = max_relative_error(g_manual, g_ref);
  r.rel_err_fd = max_relative_error(g_manual, central_difference(value(held), p.B, options.eps_linear()));
  r.rel_err_exact_fd = max_relative_error(g_exact, richardson_difference(value(exact), p.B, options.eps_exact()));
  r.exact_fd_resolvable = c.exact_fd_resolvable;
  r.eq11_vs_exact = max_relative_error(g_manual, g_exact);
  r.eq11_vs_exact_norm = norm_gap(g_manual, g_exact);
  return r;
}

GradcheckReport run_gradcheck(const GradcheckOptions& options) {
  std::vector<LayerCase> cases = {
      random_layer_case(8, 6, 3, 3, BrdfOptions(), torch::kFloat64, options.seed())};
  if (options.extremes()) {
    auto extra = extreme_layer_cases(torch::kFloat64, options.seed());
    cases.insert(cases.end(), extra.begin(), extra.end());
  }
  GradcheckReport report;
  report.reprojection.layer = "reprojection";
  report.distance_measure.layer = "distance_measure";
  for (const auto& c : cases) {
    report.reprojection.cases.push_back(check_reprojection(c, options));
    report.distance_measure.cases.push_back(check_distance_measure(c, options));
  }
  bool passed = true;
  for (LayerReport* l : {&report.reprojection, &report.distance_measure}) {
    std::vector<double> gaps;
    for (const auto& r : l->cases) {
      l->max_rel_err_autograd = std::max(l->max_rel_err_autograd, r.rel_err_autograd);
      l->max_rel_err_fd = std::max(l->max_rel_err_fd, r.rel_err_fd);
      if (r.exact_fd_resolvable) l->max_rel_err_exact_fd = std::max(l->max_rel_err_exact_fd, r.rel_err_exact_fd);
      l->max_eq11_vs_exact = std::max(l->max_eq11_vs_exact, r.eq11_vs_exact);
      l->max_eq11_vs_exact_norm = std::max(l->max_eq11_vs_exact_norm, r.eq11_vs_exact_norm);
      gaps.push_back(r.eq11_vs_exact_norm);
    }
    l->median_eq11_vs_exact_norm = median(gaps);
    passed = passed && l->max_rel_err_autograd <= options.tol_autograd() && l->max_rel_err_fd <= options.tol_fd() &&
             l->max_rel_err_exact_fd <= options.tol_fd();
  }
  report.passed = passed;
  return report;
}

}  // namespace den
