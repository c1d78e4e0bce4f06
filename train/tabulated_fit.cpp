#include <den/train/tabulated_fit.h>

#include <den/util/checks.h>
#include <den/modules/reprojection_function.h>
#include <den/train/baselines/baseline.h>

#include <sstream>

namespace den {
namespace {

torch::Tensor scalar(double v) { return torch::tensor(v, torch::kFloat64); }

class TabulatedFit final : public FittedSvbrdf {
 public:
  TabulatedFit(std::string method, torch::Tensor z, TabulatedSvbrdf model)
      : method_(std::move(method)), z_(std::move(z)), model_(std::move(model)) {
    TORCH_CHECK(z_.dim() == 2 && z_.size(1) == model_.n_c(), method_, ": z has shape ", shape_string(z_),
                "; expected [n_p, n_c] with n_c = ", model_.n_c());
    check_finite(z_, "z");
  }
  std::string method() const override { return method_; }
  int64_t n_c() const override { return model_.n_c(); }
  torch::Tensor weights() const override { return z_; }

  torch::Tensor render(const PreparedObservations& obs) const override {
    TORCH_CHECK(obs.n_p() == z_.size(0), method_, ": render got ", obs.n_p(), " points; the fit has ",
                z_.size(0));
    TORCH_CHECK(obs.channels() == model_.channels(), method_, ": render got ", obs.channels(),
                " channels; the fit has ", model_.channels());
    return render_svbrdf(z_, model_, obs);
  }

  nlohmann::json parameters() const override { return tabulated_basis_json(model_); }
  const TabulatedSvbrdf& model() const { return model_; }

  std::map<std::string, torch::Tensor> state() const override {
    const auto& o = model_.options();
    return {{"B", model_.basis()},
            {"z", z_},
            {"f0", model_.f0().to(torch::kFloat64)},
            {"n_s", scalar(static_cast<double>(o.n_s()))},
            {"n_t", scalar(static_cast<double>(o.n_t()))},
            {"shadowing", scalar(o.shadowing())},
            {"fresnel", scalar(o.fresnel())},
            {"colocated", scalar(o.colocated())}};
  }

 private:
  std::string method_;
  torch::Tensor z_;
  TabulatedSvbrdf model_;
};

}  // namespace

const TabulatedSvbrdf* tabulated_model(const FittedSvbrdf& fit) {
  const auto* t = dynamic_cast<const TabulatedFit*>(&fit);
  return t ? &t->model() : nullptr;
}

namespace {

double scalar_entry(const std::map<std::string, torch::Tensor>& state, const std::string& key,
                    const std::string& method) {
  const auto& t = state_entry(state, key, method);
  TORCH_CHECK(t.numel() == 1, method, " state: entry '", key, "' has shape ", shape_string(t),
              "; expected a scalar");
  return t.item<double>();
}
}  // namespace

std::unique_ptr<FittedSvbrdf> make_tabulated_fit(const std::string& method, const torch::Tensor& z,
                                                 const TabulatedSvbrdf& model) {
  return std::make_unique<TabulatedFit>(method, z.detach().to(model.dtype()).contiguous(), model.snapshot());
}

std::unique_ptr<FittedSvbrdf> load_tabulated_fit(const std::string& method,
                                                 const std::map<std::string, torch::Tensor>& state) {
  auto brdf = BrdfOptions()
                  .n_s(static_cast<int64_t>(scalar_entry(state, "n_s", method)))
                  .n_t(static_cast<int64_t>(scalar_entry(state, "n_t", method)))
                  .shadowing(scalar_entry(state, "shadowing", method) != 0)
                  .fresnel(scalar_entry(state, "fresnel", method) != 0)
                  .colocated(scalar_entry(state, "colocated", method) != 0);
  const auto& f0 = state_entry(state, "f0", method);
  const auto& B = state_entry(state, "B", method);
  return make_tabulated_fit(method, state_entry(state, "z", method),
                            TabulatedSvbrdf(B, f0.to(B.scalar_type()), brdf, method + " state: B"));
}

nlohmann::json tabulated_basis_json(const TabulatedSvbrdf& model) {
  auto B = model.basis().detach().to(torch::kFloat64).contiguous();
  auto f0 = model.f0().to(torch::kFloat64).contiguous();
  const int64_t n_s = B.size(0) - 1, n_c = B.size(1), C = B.size(2);
  auto theta = ndf_sample_angles(n_s);
  auto q = specular_weights(n_s).view({n_s, 1, 1});
  auto ks = (B.narrow(0, 0, n_s) * q).sum(0);
  nlohmann::json j;
  j["model"] = "tabulated";
  j["n_s"] = n_s;
  j["n_c"] = n_c;
  j["channels"] = C;
  j["f0"] = f0[0].item<double>();  // one value for every basis in den's fits (the model's F0)
  j["f0_per_basis"] = std::vector<double>(f0.data_ptr<double>(), f0.data_ptr<double>() + n_c);
  j["theta_h"] = std::vector<double>(theta.data_ptr<double>(), theta.data_ptr<double>() + n_s);
  j["note"] = "ndf[c][channel][k] at theta_h[k] = (pi/2)(k/n_s)^2, linear in sqrt(theta_h/(pi/2)) between samples; "
              "k_s = integral of (h.n) D dw; rho = k_d/pi + D S(i) S(o) F / (4 (i.n)(o.n))";
  for (int64_t c = 0; c < n_c; ++c) {
    nlohmann::json basis;
    for (int64_t col = 0; col < C; ++col) {
      auto d = B.narrow(0, 0, n_s).select(1, c).select(1, col).contiguous();
      basis["ndf"].push_back(std::vector<double>(d.data_ptr<double>(), d.data_ptr<double>() + n_s));
      basis["k_d"].push_back(B[n_s][c][col].item<double>());
      basis["k_s"].push_back(ks[c][col].item<double>());
    }
    j["bases"].push_back(basis);
  }
  return j;
}

std::string tabulated_basis_csv(const torch::Tensor& B_in) {
  auto B = B_in.detach().to(torch::kFloat64).contiguous();
  const int64_t n_s = B.size(0) - 1, n_c = B.size(1), C = B.size(2);
  auto theta = ndf_sample_angles(n_s);
  std::ostringstream csv;
  csv << "k,theta_h";
  const char* names[] = {"r", "g", "b"};
  for (int64_t c = 0; c < n_c; ++c)
    for (int64_t col = 0; col < C; ++col) csv << ",D" << c << "_" << (C == 1 ? "y" : names[col]);
  csv << "\n";
  csv.precision(9);
  for (int64_t k = 0; k <= n_s; ++k) {
    if (k < n_s) csv << k << "," << theta[k].item<double>();
    else csv << "k_d,";
    for (int64_t c = 0; c < n_c; ++c)
      for (int64_t col = 0; col < C; ++col) csv << "," << B[k][c][col].item<double>();
    csv << "\n";
  }
  return csv.str();
}

}  // namespace den
