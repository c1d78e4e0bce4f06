#include <den/train/adam_step.h>

#include <den/train/adam_kernel.h>

#include <c10/util/string_utils.h>

#include <cmath>
#include <string>
#include <vector>

namespace den {
namespace {
std::string state_key(const torch::Tensor& p) { return c10::guts::to_string(p.unsafeGetTensorImpl()); }

bool fusable_tensor(const torch::Tensor& t, const torch::Tensor& p) {
  return t.defined() && t.device().is_cpu() && t.is_contiguous() && t.scalar_type() == p.scalar_type() &&
         t.sizes() == p.sizes();
}

/// Appends p's job (creating its state as Adam::step does on its first step) and advances its step count.
template <typename scalar_t>
void add_job(torch::optim::Adam& adam, const torch::optim::AdamOptions& o, const torch::Tensor& p,
             std::vector<detail::AdamJob<scalar_t>>& jobs) {
  auto& states = adam.state();
  const std::string key = state_key(p);
  auto it = states.find(key);
  if (it == states.end()) {
    auto s = std::make_unique<torch::optim::AdamParamState>();
    s->step(0);
    s->exp_avg(torch::zeros_like(p, torch::MemoryFormat::Preserve));
    s->exp_avg_sq(torch::zeros_like(p, torch::MemoryFormat::Preserve));
    it = states.emplace(key, std::move(s)).first;
  }
  auto& s = static_cast<torch::optim::AdamParamState&>(*it->second);
  s.step(s.step() + 1);
  const double beta1 = std::get<0>(o.betas()), beta2 = std::get<1>(o.betas());
  const double bc1 = 1 - std::pow(beta1, s.step()), bc2 = 1 - std::pow(beta2, s.step());
  jobs.push_back({p.data_ptr<scalar_t>(), p.grad().data_ptr<scalar_t>(), s.exp_avg().data_ptr<scalar_t>(),
                  s.exp_avg_sq().data_ptr<scalar_t>(), p.numel(), static_cast<scalar_t>(beta1),
                  static_cast<scalar_t>(1 - beta1), static_cast<scalar_t>(beta2), static_cast<scalar_t>(1 - beta2),
                  static_cast<scalar_t>(std::sqrt(bc2)), static_cast<scalar_t>(o.eps()),
                  static_cast<scalar_t>(-(o.lr() / bc1))});
}

template <typename scalar_t>
void fused_step(torch::optim::Adam& adam) {
  std::vector<detail::AdamJob<scalar_t>> jobs;
  for (auto& group : adam.param_groups()) {
    const auto& o = static_cast<const torch::optim::AdamOptions&>(group.options());
    for (auto& p : group.params())
      if (p.grad().defined()) add_job(adam, o, p, jobs);
  }
  detail::adam_update(jobs.data(), static_cast<int64_t>(jobs.size()));
}
}  // namespace

namespace {
/// adam_step_fuses's answer, and the dtype of the parameters with a gradient (none: no gradient at all).
bool fusable(torch::optim::Adam& adam, c10::optional<torch::ScalarType>& dtype) {
  dtype.reset();
  for (auto& group : adam.param_groups()) {
    const auto& o = static_cast<const torch::optim::AdamOptions&>(group.options());
    if (o.weight_decay() != 0 || o.amsgrad()) return false;
    for (auto& p : group.params()) {
      if (!p.grad().defined()) continue;
      if (p.scalar_type() != torch::kFloat32 && p.scalar_type() != torch::kFloat64) return false;
      if (dtype && *dtype != p.scalar_type()) return false;
      dtype = p.scalar_type();
      if (!fusable_tensor(p, p) || !fusable_tensor(p.grad(), p)) return false;
      auto it = adam.state().find(state_key(p));
      if (it == adam.state().end()) continue;
      const auto& s = static_cast<const torch::optim::AdamParamState&>(*it->second);
      if (!fusable_tensor(s.exp_avg(), p) || !fusable_tensor(s.exp_avg_sq(), p)) return false;
    }
  }
  return true;
}
}  // namespace

bool adam_step_fuses(torch::optim::Adam& adam) {
  c10::optional<torch::ScalarType> dtype;
  return fusable(adam, dtype);
}

void adam_step(torch::optim::Adam& adam) {
  c10::optional<torch::ScalarType> dtype;
  if (!fusable(adam, dtype)) {
    adam.step();
    return;
  }
  if (!dtype) return;  // no gradient: Adam::step would change nothing either
  torch::NoGradGuard no_grad;
  if (*dtype == torch::kFloat64) return fused_step<double>(adam);
  fused_step<float>(adam);
}

}  // namespace den
