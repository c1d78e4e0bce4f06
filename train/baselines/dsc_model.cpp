#include <den/train/baselines/dsc_model.h>

#include <den/brdf/cook_torrance.h>
#include <den/train/baselines/baseline.h>
#include <den/util/checks.h>

#include <cmath>

namespace den {

torch::Tensor render_clusters(const torch::Tensor& labels, const CookTorranceClusters& p,
                              const std::array<torch::Tensor, 4>& cos, const torch::Tensor& R) {
  auto alpha = p.alpha.index_select(0, labels).unsqueeze(1);  // [n_p, 1]
  auto f0 = p.f0.index_select(0, labels).unsqueeze(1);
  auto spec = cook_torrance_specular(cos[0], cos[1], cos[2], cos[3], alpha, f0);  // [n_p, m]
  auto rho = p.kd.index_select(0, labels).unsqueeze(1) / M_PI +
             p.ks.index_select(0, labels).unsqueeze(1) * spec.unsqueeze(-1);
  return rho * R;
}

namespace {
class DscSvbrdf : public FittedSvbrdf {
 public:
  DscSvbrdf(torch::Tensor labels, CookTorranceClusters params) : labels_(std::move(labels)), p_(std::move(params)) {}
  std::string method() const override { return "dsc"; }
  int64_t n_c() const override { return p_.n_c(); }

  torch::Tensor render(const PreparedObservations& obs) const override {
    TORCH_CHECK(obs.n_p() == labels_.size(0) && obs.channels() == p_.kd.size(1),
                "DSC render: the observations must be [n_p, m, C] = [", labels_.size(0), ", m, ", p_.kd.size(1),
                "] (the fitted points and channels), got ", shape_string(obs.target));
    torch::NoGradGuard no_grad;
    auto cos = dsc_cosines(obs.cosines.to(torch::kFloat64));
    return render_clusters(labels_, p_, cos, obs.radiance.to(torch::kFloat64)).to(obs.dtype());
  }

  torch::Tensor weights() const override { return torch::one_hot(labels_, n_c()).to(torch::kFloat64); }

  nlohmann::json parameters() const override {
    nlohmann::json j;
    j["method"] = "dsc";
    j["model"] = "cook_torrance_beckmann_smith_schlick";
    j["n_c"] = n_c();
    auto counts = torch::bincount(labels_, {}, n_c());
    auto to_vec = [](const torch::Tensor& t) {
      auto c = t.contiguous();
      return std::vector<double>(c.data_ptr<double>(), c.data_ptr<double>() + c.numel());
    };
    j["clusters"] = nlohmann::json::array();
    for (int64_t c = 0; c < n_c(); ++c) {
      j["clusters"].push_back({{"k_d", to_vec(p_.kd[c])},
                               {"k_s", to_vec(p_.ks[c])},
                               {"alpha", p_.alpha[c].item<double>()},
                               {"f0", p_.f0[c].item<double>()},
                               {"points", counts[c].item<int64_t>()}});
    }
    return j;
  }

  std::map<std::string, torch::Tensor> state() const override {
    return {{"labels", labels_}, {"kd", p_.kd}, {"ks", p_.ks}, {"alpha", p_.alpha}, {"f0", p_.f0}};
  }

 private:
  torch::Tensor labels_;  // [n_p] int64
  CookTorranceClusters p_;
};

}  // namespace

std::unique_ptr<FittedSvbrdf> make_dsc_fit(torch::Tensor labels, CookTorranceClusters params) {
  return std::make_unique<DscSvbrdf>(std::move(labels), std::move(params));
}

std::unique_ptr<FittedSvbrdf> load_dsc(const std::map<std::string, torch::Tensor>& state) {
  auto get = [&](const char* name) { return state_entry(state, name, "load_dsc"); };
  auto labels = get("labels"), kd = get("kd"), ks = get("ks"), alpha = get("alpha"), f0 = get("f0");
  TORCH_CHECK(kd.dim() == 2 && kd.size(0) >= 1 && (kd.size(1) == 1 || kd.size(1) == 3),
              "load_dsc: field 'kd' must be [n_c, C] with C = 1 or 3, got ", shape_string(kd));
  const int64_t n_c = kd.size(0), C = kd.size(1);
  const std::string expected_nc = "[" + std::to_string(n_c) + "]";
  const std::string expected_kd = "[" + std::to_string(n_c) + ", " + std::to_string(C) + "]";
  TORCH_CHECK(ks.dim() == 2 && ks.size(0) == n_c && ks.size(1) == C, "load_dsc: field 'ks' must be ",
              expected_kd, " (as 'kd'), got ", shape_string(ks));
  TORCH_CHECK(alpha.dim() == 1 && alpha.size(0) == n_c, "load_dsc: field 'alpha' must be ", expected_nc,
              " (n_c of 'kd'), got ", shape_string(alpha));
  TORCH_CHECK(f0.dim() == 1 && f0.size(0) == n_c, "load_dsc: field 'f0' must be ", expected_nc,
              " (n_c of 'kd'), got ", shape_string(f0));
  TORCH_CHECK(labels.dim() == 1 && !labels.is_floating_point() && labels.scalar_type() != torch::kBool,
              "load_dsc: field 'labels' must be integer [n_p], got ", shape_string(labels), " ",
              labels.scalar_type());
  for (const auto& [name, t] : {std::pair<const char*, torch::Tensor>{"kd", kd}, {"ks", ks}, {"alpha", alpha},
                                {"f0", f0}})
    check_finite(t, (std::string("load_dsc: field '") + name + "'").c_str());
  CookTorranceClusters p;
  p.kd = kd.to(torch::kFloat64).contiguous();
  p.ks = ks.to(torch::kFloat64).contiguous();
  p.alpha = alpha.to(torch::kFloat64).contiguous();
  p.f0 = f0.to(torch::kFloat64).contiguous();
  auto l = labels.to(torch::kInt64).contiguous();
  TORCH_CHECK(l.numel() == 0 || (l.min().item<int64_t>() >= 0 && l.max().item<int64_t>() < n_c),
              "load_dsc: field 'labels' must lie in [0, ", n_c, ")");
  TORCH_CHECK((p.kd >= 0).all().item<bool>() && (p.ks >= 0).all().item<bool>(),
              "load_dsc: fields 'kd' and 'ks' must be >= 0");
  TORCH_CHECK((p.alpha > 0).all().item<bool>(), "load_dsc: field 'alpha' must be > 0");
  return make_dsc_fit(l, p);
}

}  // namespace den
