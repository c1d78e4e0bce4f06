#include <den/train/baselines/acls_model.h>
#include <den/util/tensor_options.h>
#include <den/util/tensor_options.h>

#include <den/train/baselines/baseline.h>
#include <den/util/checks.h>

#include <cmath>

namespace den {
namespace {
// Observations per chunk of the accumulations: the table step's outer products are (4 n_c)^2 values per
// observation and channel, so 2^14 observations bound a chunk to ~60 MB at n_c = 3, C = 3.
constexpr int64_t kChunkObservations = int64_t{1} << 14;
}  // namespace

BivariateLookup grid_lookup(const torch::Tensor& P, int64_t n_h, int64_t n_d) {
  // Cosines clamped to [0, 1]: below the horizon the observation is masked anyway, and the clamp keeps every
  // lookup inside the table (acos of a rounding excess over 1 would be NaN).
  torch::Tensor cos_h, cos_d;
  if (P.size(2) == 1) {  // co-located: h = i, so h.n = i.n, and i.h = 1
    cos_h = P.select(2, 0).clamp(0.0, 1.0);
    cos_d = torch::ones_like(cos_h);
  } else {
    cos_h = P.select(2, 2).clamp(0.0, 1.0);
    cos_d = P.select(2, 3).clamp(0.0, 1.0);
  }
  auto theta_h = torch::acos(cos_h), theta_d = torch::acos(cos_d);
  // Continuous grid coordinates: u = sqrt(theta_h / (pi/2)) (n_h - 1), v = theta_d / (pi/2) (n_d - 1).
  auto u = torch::sqrt(theta_h / (M_PI / 2)).clamp(0.0, 1.0) * static_cast<double>(n_h - 1);
  auto v = (theta_d / (M_PI / 2)).clamp(0.0, 1.0) * static_cast<double>(n_d - 1);
  // The lower corner stops at n - 2 so that the upper one exists; the weight is then 1 at the last sample.
  auto a0 = u.floor().clamp(0, static_cast<double>(n_h - 2));
  auto b0 = v.floor().clamp(0, static_cast<double>(n_d - 2));
  auto tu = (u - a0).clamp(0.0, 1.0), tv = (v - b0).clamp(0.0, 1.0);
  auto a = a0.to(torch::kInt64), b = b0.to(torch::kInt64);
  BivariateLookup l;
  l.cell = torch::stack({a * n_d + b, (a + 1) * n_d + b, a * n_d + b + 1, (a + 1) * n_d + b + 1}, 2);
  l.weight = torch::stack({(1 - tu) * (1 - tv), tu * (1 - tv), (1 - tu) * tv, tu * tv}, 2);
  return l;
}

// Point ranges [begin, end) of about kChunkObservations observations each.
std::vector<std::pair<int64_t, int64_t>> point_chunks(int64_t n_p, int64_t m) {
  const int64_t step = std::max<int64_t>(1, kChunkObservations / std::max<int64_t>(m, 1));
  std::vector<std::pair<int64_t, int64_t>> out;
  for (int64_t p = 0; p < n_p; p += step) out.emplace_back(p, std::min(n_p, p + step));
  return out;
}

// The bases' values at the observations of points [p0, p1): [p1 - p0, m, C, n_c]. tables [n_c, C, n_h, n_d].
torch::Tensor basis_values(const torch::Tensor& tables, const BivariateLookup& l, int64_t p0, int64_t p1) {
  const int64_t n_c = tables.size(0), C = tables.size(1);
  auto flat = tables.reshape({n_c * C, -1});  // [n_c C, cells]
  auto cell = l.cell.narrow(0, p0, p1 - p0), weight = l.weight.narrow(0, p0, p1 - p0);  // [np, m, 4]
  auto vals = flat.index_select(1, cell.reshape({-1})).view({n_c, C, cell.size(0), cell.size(1), 4});
  auto f = (vals * weight.unsqueeze(0).unsqueeze(0)).sum(-1);  // [n_c, C, np, m]
  return f.permute({2, 3, 1, 0});
}

torch::Tensor render_bivariate(const BivariateLookup& lookup, const torch::Tensor& R, const torch::Tensor& w,
                               const torch::Tensor& tables) {
  auto out = torch::zeros_like(R);
  for (auto [p0, p1] : point_chunks(R.size(0), R.size(1))) {
    auto f = basis_values(tables, lookup, p0, p1);                       // [np, m, C, n_c]
    auto rho = (f * w.narrow(0, p0, p1 - p0).view({p1 - p0, 1, 1, -1})).sum(-1);
    out.narrow(0, p0, p1 - p0).copy_(rho * R.narrow(0, p0, p1 - p0));
  }
  return out;
}

namespace {

class AclsSvbrdf : public FittedSvbrdf {
 public:
  AclsSvbrdf(torch::Tensor w, torch::Tensor tables) : w_(std::move(w)), tables_(std::move(tables)) {}
  std::string method() const override { return "acls"; }
  int64_t n_c() const override { return w_.size(1); }

  torch::Tensor render(const PreparedObservations& obs) const override {
    const int64_t C = tables_.size(1);
    TORCH_CHECK(obs.n_p() == w_.size(0) && obs.channels() == C, "ACLS render: the observations must be [n_p, m, C] = [",
                w_.size(0), ", m, ", C, "] (the fitted points and channels), got ", shape_string(obs.target));
    torch::NoGradGuard no_grad;
    auto lookup = grid_lookup(obs.cosines.to(torch::kFloat64), tables_.size(2), tables_.size(3));
    return render_bivariate(lookup, obs.radiance.to(torch::kFloat64), w_, tables_).to(obs.dtype());
  }

  torch::Tensor weights() const override { return w_; }

  nlohmann::json parameters() const override {
    const int64_t n_h = tables_.size(2), n_d = tables_.size(3), C = tables_.size(1);
    nlohmann::json j;
    j["method"] = "acls";
    j["model"] = "bivariate_tabulated_bilinear";
    j["n_c"] = n_c();
    j["channels"] = C;
    auto u = torch::linspace(0.0, 1.0, n_h, kF64);
    j["grid"] = {{"theta_h", to_vector(u * u * (M_PI / 2))},
                 {"theta_h_mapping", "theta_h = (pi/2) (a / (n_theta_h - 1))^2"},
                 {"theta_d", to_vector(torch::linspace(0.0, M_PI / 2, n_d, kF64))},
                 {"theta_d_mapping", "theta_d = (pi/2) b / (n_theta_d - 1)"}};
    j["bases"] = nlohmann::json::array();
    auto mean_w = w_.mean(0);
    for (int64_t c = 0; c < n_c(); ++c) {
      nlohmann::json per_channel = nlohmann::json::array();
      for (int64_t k = 0; k < C; ++k) {
        nlohmann::json rows = nlohmann::json::array();
        for (int64_t a = 0; a < n_h; ++a) rows.push_back(to_vector(tables_[c][k][a]));
        per_channel.push_back(rows);
      }
      j["bases"].push_back({{"table", per_channel},  // [C][n_theta_h][n_theta_d]
                            {"mean_weight", mean_w[c].item<double>()}});
    }
    return j;
  }

  std::map<std::string, torch::Tensor> state() const override { return {{"weights", w_}, {"tables", tables_}}; }

 private:
  torch::Tensor w_;       // [n_p, n_c] float64
  torch::Tensor tables_;  // [n_c, C, n_h, n_d] float64
};

}  // namespace

std::unique_ptr<FittedSvbrdf> make_acls_fit(torch::Tensor w, torch::Tensor tables) {
  return std::make_unique<AclsSvbrdf>(std::move(w), std::move(tables));
}

std::unique_ptr<FittedSvbrdf> load_acls(const std::map<std::string, torch::Tensor>& state) {
  auto get = [&](const char* name) { return state_entry(state, name, "load_acls"); };
  auto w = get("weights"), tables = get("tables");
  check_finite(tables, "load_acls: field 'tables'");
  check_finite(w, "load_acls: field 'weights'");
  TORCH_CHECK(tables.dim() == 4 && tables.size(0) >= 1 && (tables.size(1) == 1 || tables.size(1) == 3) &&
                  tables.size(2) >= 2 && tables.size(3) >= 2,
              "load_acls: field 'tables' must be [n_c, C, n_theta_h, n_theta_d] with C = 1 or 3 and both grid "
              "sizes >= 2, got ", shape_string(tables));
  const int64_t n_c = tables.size(0);
  TORCH_CHECK(w.dim() == 2 && w.size(1) == n_c, "load_acls: field 'weights' must be [n_p, ", n_c,
              "] (n_c of 'tables'), got ", shape_string(w));
  TORCH_CHECK((w >= 0).all().item<bool>(), "load_acls: field 'weights' must be >= 0");
  TORCH_CHECK((tables >= 0).all().item<bool>(), "load_acls: field 'tables' must be >= 0");
  return make_acls_fit(w.to(torch::kFloat64).contiguous(), tables.to(torch::kFloat64).contiguous());
}

}  // namespace den
