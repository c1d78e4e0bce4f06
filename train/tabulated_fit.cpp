#include <train/tabulated_fit.h>

#include <den/util/checks.h>
#include <modules/reprojection.h>

#include <sstream>

namespace den {
namespace {

constexpr int64_t kChunk = 4096;  // points per rendering chunk: bounds the [p, m, n_c, C] temporaries

torch::Tensor scalar(double v) { return torch::tensor(v, torch::kFloat64); }

class TabulatedFit final : public FittedSvbrdf {
 public:
  TabulatedFit(std::string method, torch::Tensor z, torch::Tensor B, double f0, BrdfOptions brdf)
      : method_(std::move(method)), z_(std::move(z)), B_(std::move(B)), f0_(f0), brdf_(std::move(brdf)), rp_(nullptr) {
    TORCH_CHECK(B_.dim() == 3 && B_.size(0) == brdf_.n_s() + 1, method_, ": B has shape ", shape_string(B_),
                "; expected [n_s + 1, n_c, C] with n_s = ", brdf_.n_s());
    TORCH_CHECK(z_.dim() == 2 && z_.size(1) == B_.size(1), method_, ": z has shape ", shape_string(z_),
                "; expected [n_p, n_c] with n_c = ", B_.size(1));
    check_finite(B_, "B");
    check_finite(z_, "z");
    // Rendering goes through RP's kernel, not the reference eval_bases: it is many times faster on a whole
    // capture and never materialises the [n_p, m, n_c, C] per-basis values.
    rp_ = ReProjection(ReProjectionOptions(B_.size(1), B_.size(2)).brdf(brdf_).f0(f0_));
    rp_->to(B_.scalar_type());
    rp_->set_basis(B_);
  }
  std::string method() const override { return method_; }
  int64_t n_c() const override { return B_.size(1); }
  torch::Tensor weights() const override { return z_; }

  torch::Tensor render(const Observations& obs) const override {
    TORCH_CHECK(obs.n_p() == z_.size(0), method_, ": render got ", obs.n_p(), " points; the fit has ",
                z_.size(0));
    TORCH_CHECK(obs.channels() == B_.size(2), method_, ": render got ", obs.channels(),
                " channels; the fit has ", B_.size(2));
    torch::NoGradGuard no_grad;
    const auto dtype = B_.scalar_type();
    auto z = z_.to(dtype);
    std::vector<torch::Tensor> parts;
    for (int64_t s = 0; s < obs.n_p(); s += kChunk) {
      // Prepared chunk by chunk: the whole capture's terms in the fit's dtype would be gigabytes.
      auto idx = torch::arange(s, std::min(obs.n_p(), s + kChunk), torch::kInt64);
      auto L = obs.L.dim() == 3 && obs.L.size(0) == obs.n_p() ? obs.L.index_select(0, idx) : obs.L;
      Observations chunk{obs.I.index_select(0, idx).to(dtype), obs.P.index_select(0, idx).to(dtype), L.to(dtype),
                         obs.M.index_select(0, idx)};
      parts.push_back(rp_->forward(z.index_select(0, idx), prepare(chunk, brdf_, method_ + " render")));
    }
    return torch::cat(parts).to(obs.I.scalar_type());
  }

  nlohmann::json parameters() const override { return tabulated_basis_json(B_, f0_); }

  std::map<std::string, torch::Tensor> state() const override {
    return {{"B", B_},
            {"z", z_},
            {"f0", scalar(f0_)},
            {"n_s", scalar(static_cast<double>(brdf_.n_s()))},
            {"n_t", scalar(static_cast<double>(brdf_.n_t()))},
            {"shadowing", scalar(brdf_.shadowing())},
            {"fresnel", scalar(brdf_.fresnel())},
            {"colocated", scalar(brdf_.colocated())}};
  }

 private:
  std::string method_;
  torch::Tensor z_, B_;
  double f0_;
  BrdfOptions brdf_;
  mutable ReProjection rp_;  // forward() is not const; rendering does not change it
};

double scalar_entry(const std::map<std::string, torch::Tensor>& state, const std::string& key,
                    const std::string& method) {
  const auto& t = state_entry(state, key, method);
  TORCH_CHECK(t.numel() == 1, method, " state: entry '", key, "' has shape ", shape_string(t),
              "; expected a scalar");
  return t.item<double>();
}
}  // namespace

std::unique_ptr<FittedSvbrdf> make_tabulated_fit(const std::string& method, const torch::Tensor& z,
                                                 const torch::Tensor& B, double f0, const BrdfOptions& brdf) {
  return std::make_unique<TabulatedFit>(method, z.detach().to(B.scalar_type()).contiguous(),
                                        B.detach().contiguous(), f0, brdf);
}

std::unique_ptr<FittedSvbrdf> load_tabulated_fit(const std::string& method,
                                                 const std::map<std::string, torch::Tensor>& state) {
  auto brdf = BrdfOptions()
                  .n_s(static_cast<int64_t>(scalar_entry(state, "n_s", method)))
                  .n_t(static_cast<int64_t>(scalar_entry(state, "n_t", method)))
                  .shadowing(scalar_entry(state, "shadowing", method) != 0)
                  .fresnel(scalar_entry(state, "fresnel", method) != 0)
                  .colocated(scalar_entry(state, "colocated", method) != 0);
  return make_tabulated_fit(method, state_entry(state, "z", method), state_entry(state, "B", method),
                            scalar_entry(state, "f0", method), brdf);
}

nlohmann::json tabulated_basis_json(const torch::Tensor& B_in, double f0) {
  auto B = B_in.detach().to(torch::kFloat64).contiguous();
  const int64_t n_s = B.size(0) - 1, n_c = B.size(1), C = B.size(2);
  auto theta = ndf_sample_angles(n_s);
  auto q = specular_weights(n_s).view({n_s, 1, 1});
  auto ks = (B.narrow(0, 0, n_s) * q).sum(0);
  nlohmann::json j;
  j["model"] = "tabulated";
  j["n_s"] = n_s;
  j["n_c"] = n_c;
  j["channels"] = C;
  j["f0"] = f0;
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
