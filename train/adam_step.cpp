#include <den/train/adam_step.h>

#include <den/modules/detail/kernel_isa.h>

#include <c10/util/string_utils.h>

#include <cmath>
#include <string>
#include <vector>

namespace den {
namespace {
/// One tensor's update: its pointers, size and the step's constants, each rounded to scalar_t as ATen rounds a
/// Scalar argument.
template <typename scalar_t>
struct AdamJob {
  scalar_t* p;
  const scalar_t* g;
  scalar_t* m;
  scalar_t* v;
  int64_t n;
  scalar_t beta1, one_minus_beta1, beta2, one_minus_beta2, sqrt_bc2, eps, neg_step_size;
};

/// The update of LibTorch 1.13's Adam::step, per element, in the order of its operations:
///   exp_avg.mul_(beta1).add_(grad, 1 - beta1)           m = fma(1 - b1, g, m * b1)
///   exp_avg_sq.mul_(beta2).addcmul_(grad, grad, 1 - b2)  v = fma((1 - b2) * g, g, v * b2)
///   denom = (exp_avg_sq.sqrt() / sqrt(bc2)).add_(eps)    d = sqrt(v) / sqrt(bc2) + eps
///   p.addcdiv_(exp_avg, denom, -step_size)               p = p + (-step_size * m) / d
/// (ATen's vectorised add with alpha and addcmul fuse their multiply-add; addcdiv does not.) No product here is
/// left for the compiler to contract: each fused one is written as std::fma, the others end in a division.
template <typename scalar_t>
struct AdamBody {
  static DEN_ALWAYS_INLINE void run(const std::vector<AdamJob<scalar_t>>& jobs, int64_t begin, int64_t end) {
    for (int64_t k = begin; k < end; ++k) {
      const AdamJob<scalar_t>& j = jobs[k];
      scalar_t* __restrict p = j.p;
      const scalar_t* __restrict g = j.g;
      scalar_t* __restrict m = j.m;
      scalar_t* __restrict v = j.v;
      for (int64_t i = 0; i < j.n; ++i) {
        const scalar_t mi = std::fma(j.one_minus_beta1, g[i], m[i] * j.beta1);
        const scalar_t vi = std::fma(j.one_minus_beta2 * g[i], g[i], v[i] * j.beta2);
        const scalar_t d = std::sqrt(vi) / j.sqrt_bc2 + j.eps;
        p[i] = p[i] + (j.neg_step_size * mi) / d;
        m[i] = mi;
        v[i] = vi;
      }
    }
  }
};

std::string state_key(const torch::Tensor& p) { return c10::guts::to_string(p.unsafeGetTensorImpl()); }

bool fusable_tensor(const torch::Tensor& t, const torch::Tensor& p) {
  return t.defined() && t.device().is_cpu() && t.is_contiguous() && t.scalar_type() == p.scalar_type() &&
         t.sizes() == p.sizes();
}

/// Appends p's job (creating its state as Adam::step does on its first step) and advances its step count.
template <typename scalar_t>
void add_job(torch::optim::Adam& adam, const torch::optim::AdamOptions& o, const torch::Tensor& p,
             std::vector<AdamJob<scalar_t>>& jobs) {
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
  std::vector<AdamJob<scalar_t>> jobs;
  for (auto& group : adam.param_groups()) {
    const auto& o = static_cast<const torch::optim::AdamOptions&>(group.options());
    for (auto& p : group.params())
      if (p.grad().defined()) add_job(adam, o, p, jobs);
  }
  detail::run_kernel<AdamBody<scalar_t>>(jobs, 0, static_cast<int64_t>(jobs.size()));
}
}  // namespace

bool adam_step_fuses(torch::optim::Adam& adam) {
  c10::optional<torch::ScalarType> dtype;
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

void adam_step(torch::optim::Adam& adam) {
  if (!adam_step_fuses(adam)) {
    adam.step();
    return;
  }
  torch::NoGradGuard no_grad;
  c10::optional<torch::ScalarType> dtype;
  for (auto& group : adam.param_groups())
    for (auto& p : group.params())
      if (p.grad().defined()) dtype = p.scalar_type();
  if (!dtype) return;
  if (*dtype == torch::kFloat64) return fused_step<double>(adam);
  fused_step<float>(adam);
}

}  // namespace den
