// The layers and the whole network on every extreme case (and the random one), float32 and float64: outputs
// and gradients stay finite, masked observations render 0 and pass no gradient.
#include <gtest/gtest.h>

#include <den/modules/den.h>
#include <den/modules/layer_cases.h>

#include <cctype>
#include <string>
#include <vector>

namespace {

struct ExtremeParam {
  den::LayerCase c;
  torch::ScalarType dtype;
};

std::vector<ExtremeParam> all_params() {
  std::vector<ExtremeParam> out;
  for (auto dtype : {torch::kFloat32, torch::kFloat64}) {
    out.push_back({den::random_layer_case(8, 6, 3, 3, den::BrdfOptions(), dtype, 7), dtype});
    for (auto& c : den::extreme_layer_cases(dtype, 7)) out.push_back({c, dtype});
  }
  return out;
}

// "masked-points-and-image" + float32 -> "MaskedPointsAndImageFloat32".
std::string param_name(const ::testing::TestParamInfo<ExtremeParam>& info) {
  std::string s;
  bool upper = true;
  for (char ch : info.param.c.name) {
    if (!std::isalnum(static_cast<unsigned char>(ch))) {
      upper = true;
      continue;
    }
    s += upper ? static_cast<char>(std::toupper(static_cast<unsigned char>(ch))) : ch;
    upper = false;
  }
  return s + (info.param.dtype == torch::kFloat32 ? "Float32" : "Float64");
}

bool finite(const torch::Tensor& t) { return t.defined() && torch::isfinite(t).all().item<bool>(); }

// Points without any valid observation.
torch::Tensor fully_masked(const den::PreparedObservations& obs) { return ~obs.mask.any(1); }

class ExtremeCase : public ::testing::TestWithParam<ExtremeParam> {
 protected:
  void SetUp() override {
    const auto& c = GetParam().c;
    ASSERT_EQ(c.B.scalar_type(), GetParam().dtype);
    obs = den::prepare(c.obs, c.brdf, c.name);
    // The masked case must exercise the fully-masked-point checks below.
    if (c.name == "masked-points-and-image") ASSERT_EQ(fully_masked(obs).sum().item<int64_t>(), 2);
    n_c = c.B.size(1);
    channels = c.B.size(2);
  }

  den::ReProjection make_rp(bool exact) const {
    const auto& c = GetParam().c;
    den::ReProjection rp(den::TabulatedSvbrdf::neutral(n_c, channels, c.brdf),
                         den::ReProjectionOptions().exact_shadowing(exact));
    rp->to(GetParam().dtype);
    rp->set_basis(c.B);
    torch::NoGradGuard no_grad;
    rp->f0.copy_(c.f0);
    return rp;
  }

  den::DistanceMeasure make_dm() const {
    const auto& c = GetParam().c;
    den::DistanceMeasure dm(den::TabulatedSvbrdf::neutral(n_c, channels, c.brdf));
    dm->to(GetParam().dtype);
    dm->copy_from(c.B);
    torch::NoGradGuard no_grad;
    dm->f0.copy_(c.f0);
    return dm;
  }

  // Reconstruction-style losses of a rendering: the Eq. 10 MSE and a mean absolute error.
  std::vector<torch::Tensor> losses(const torch::Tensor& rendered) const {
    const double n = static_cast<double>(std::max<int64_t>(1, obs.n_values()));
    return {den::reconstruction_loss(rendered, obs), (rendered - obs.target).abs().sum() / n};
  }

  void check_rp(bool exact) {
    const auto& c = GetParam().c;
    for (size_t which = 0; which < 2; ++which) {
      SCOPED_TRACE(which == 0 ? "mse" : "mae");
      auto rp = make_rp(exact);
      auto z = c.z.clone().requires_grad_(true);
      auto out = rp->forward(z, obs);
      ASSERT_EQ(out.scalar_type(), GetParam().dtype);
      ASSERT_EQ(out.sizes(), obs.target.sizes());
      EXPECT_TRUE(finite(out));
      // Masked observations render exactly 0.
      auto masked = (~obs.mask).unsqueeze(-1).expand_as(out);
      if (masked.any().item<bool>()) EXPECT_EQ(out.masked_select(masked).abs().max().item<double>(), 0.0);
      auto loss = losses(out)[which];
      EXPECT_TRUE(finite(loss));
      loss.backward();
      ASSERT_TRUE(z.grad().defined());
      ASSERT_TRUE(rp->B.grad().defined());
      EXPECT_TRUE(finite(z.grad()));
      EXPECT_TRUE(finite(rp->B.grad()));
      // A point without any valid observation gets no gradient for its z row.
      auto none = fully_masked(obs);
      if (none.any().item<bool>())
        EXPECT_EQ(z.grad().index({none}).abs().max().item<double>(), 0.0);
    }
  }

  den::PreparedObservations obs;
  int64_t n_c = 0, channels = 0;
};

TEST_P(ExtremeCase, ReProjectionFiniteAndMasked) { check_rp(false); }

TEST_P(ExtremeCase, ReProjectionExactShadowingFiniteAndMasked) { check_rp(true); }

TEST_P(ExtremeCase, DistanceMeasureFinite) {
  const auto& c = GetParam().c;
  auto dm = make_dm();
  auto B = c.B.clone().requires_grad_(true);
  auto d = dm->forward(obs, B);  // the trainable path: DM's backward reaches B
  ASSERT_EQ(d.scalar_type(), GetParam().dtype);
  ASSERT_EQ(d.size(0), obs.n_p());
  ASSERT_EQ(d.size(1), n_c);
  EXPECT_TRUE(finite(d));
  EXPECT_GE(d.min().item<double>(), 0.0);
  // The buffer path gives the same distances.
  auto d_buffer = dm->forward(obs);
  EXPECT_TRUE(torch::equal(d.detach(), d_buffer));
  // A point without any valid observation gets d = 0 (header contract).
  auto none = fully_masked(obs);
  if (none.any().item<bool>()) EXPECT_EQ(d.detach().index({none}).abs().max().item<double>(), 0.0);
  // Two losses on d: the plain mean (the scale the encoder sees) and a log-scaled one.
  (d.mean() + torch::log1p(d).mean()).backward();
  ASSERT_TRUE(B.grad().defined());
  EXPECT_TRUE(finite(B.grad()));
}

TEST_P(ExtremeCase, DenForwardBackwardFinite) {
  const auto& c = GetParam().c;
  for (bool trainable_dm : {false, true}) {
    SCOPED_TRACE(trainable_dm ? "trainable dm" : "dm copy");
    torch::manual_seed(3);
    den::Den net(den::TabulatedSvbrdf::neutral(n_c, channels, c.brdf), den::DenOptions().trainable_dm(trainable_dm));
    net->to(GetParam().dtype);
    net->set_basis(c.B);
    {
      torch::NoGradGuard no_grad;
      net->rp->f0.copy_(c.f0);
      net->dm->f0.copy_(c.f0);
    }
    auto out = net->forward(obs);
    EXPECT_TRUE(finite(out.d));
    EXPECT_TRUE(finite(out.z));
    EXPECT_TRUE(finite(out.rendered));
    auto loss = den::reconstruction_loss(out.rendered, obs);
    ASSERT_TRUE(finite(loss));
    loss.backward();
    for (const auto& p : net->named_parameters()) {
      SCOPED_TRACE(p.key());
      ASSERT_TRUE(p.value().grad().defined());
      EXPECT_TRUE(finite(p.value().grad()));
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Extremes, ExtremeCase, ::testing::ValuesIn(all_params()), param_name);

}  // namespace
