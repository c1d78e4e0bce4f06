// The one pass behind validate() and prepare() (den/data/observation_values.h) against the tensor expressions it
// replaced, written out here: bit for bit, signs of zero included, and every value fault found wherever it is.
#include <den/data/observation_values.h>
#include <den/data/observations.h>

#include <gtest/gtest.h>

#include <limits>

namespace {

struct Reference {
  torch::Tensor cosines, target, radiance, rho_obs, dm_weight;
};

/// prepare()'s values as tensor expressions (den 0.x before the one pass), from docs/design.md 2 and 9.
Reference tensor_expressions(const den::Observations& obs, bool colocated) {
  Reference r;
  auto P01 = obs.P.clamp(0.0, 1.0);
  r.cosines = P01.contiguous();
  auto Mf = obs.M.to(obs.I.scalar_type()).unsqueeze(-1);
  auto cos_i = P01.select(2, 0).unsqueeze(-1);
  auto L = obs.L.expand_as(obs.I);
  if (obs.V.defined()) L = L * obs.V.unsqueeze(-1);
  r.target = (obs.I * Mf).contiguous();
  auto Lcos = L * cos_i;
  r.radiance = (Lcos * Mf).contiguous();
  auto dm_valid = obs.M & (cos_i.squeeze(-1) >= den::kMinDmCosine) & (Lcos > 0).all(-1);
  r.rho_obs = torch::where(dm_valid.unsqueeze(-1), obs.I / Lcos.clamp_min(1e-30), torch::zeros_like(obs.I));
  auto cos_h = colocated ? P01.select(2, 0) : P01.select(2, 2);
  r.dm_weight = cos_h * dm_valid.to(obs.I.scalar_type());
  return r;
}

/// Equal bit patterns (so -0 differs from +0, and the count of values must match).
bool same_bits(const torch::Tensor& a, const torch::Tensor& b) {
  if (!a.defined() || !b.defined() || a.sizes() != b.sizes() || a.scalar_type() != b.scalar_type()) return false;
  const auto as_int = a.scalar_type() == torch::kFloat64 ? torch::kInt64 : torch::kInt32;
  return torch::equal(a.contiguous().view(as_int), b.contiguous().view(as_int));
}

/// Observations with the edge values prepare must carry through: negative and -0 pixels (masked and not),
/// cosines below 0, above 1, -0 and at kMinDmCosine, a channel of zero irradiance, V of 0, 1 and between.
den::Observations edge_observations(torch::ScalarType dtype, int64_t C, bool colocated, bool with_v,
                                    const std::string& l_shape, uint64_t seed) {
  auto gen = at::detail::createCPUGenerator(seed);
  const int64_t n_p = 203, m = 7, K = colocated ? 1 : 4;  // 203 points: tasks of 64 and a remainder
  const auto opt = torch::TensorOptions().dtype(dtype);
  den::Observations o;
  o.I = torch::rand({n_p, m, C}, gen, opt) * 1.2 - 0.1;
  o.I.select(0, 3).fill_(-0.0);
  o.P = torch::rand({n_p, m, K}, gen, opt) * 1.4 - 0.2;
  o.P.select(0, 5).fill_(-0.0);
  o.P.select(0, 6).select(1, 0).fill_(den::kMinDmCosine);  // exactly the DM threshold, as a double
  o.P.select(0, 7).select(1, 0).fill_(static_cast<float>(den::kMinDmCosine));
  o.P.select(0, 8).fill_(1.0 + 1e-6);
  if (l_shape == "full") o.L = torch::rand({n_p, m, C}, gen, opt) + 0.5;
  else if (l_shape == "per-image") o.L = (torch::rand({1, m, C}, gen, opt) + 0.5);
  else o.L = (torch::rand({n_p, m, 1}, gen, opt) + 0.5);  // one value for every channel
  if (l_shape == "full") o.L.select(0, 9).select(1, 0).fill_(0.0);
  o.M = torch::rand({n_p, m}, gen, opt) > 0.2;
  if (with_v) {
    o.V = torch::rand({n_p, m}, gen, opt);
    o.V.select(0, 10).fill_(0.0);
    o.V.select(0, 11).fill_(1.0);
  }
  return o;
}

TEST(ObservationValues, PrepareMatchesTheTensorExpressionsBitForBit) {
  int cases = 0;
  for (auto dtype : {torch::kFloat32, torch::kFloat64})
    for (int64_t C : {1, 3})
      for (bool colocated : {false, true})
        for (bool with_v : {false, true})
          for (const std::string l_shape : {"full", "per-image", "per-observation"}) {
            SCOPED_TRACE(std::string(c10::toString(dtype)) + " C " + std::to_string(C) + (colocated ? " co-located" : " general") +
                         (with_v ? " with V" : " without V") + " L " + l_shape);
            const auto obs = edge_observations(dtype, C, colocated, with_v, l_shape, 7 + cases);
            const auto options = den::BrdfOptions().n_s(16).n_t(8).colocated(colocated);
            const auto p = den::prepare(obs, options);
            const auto r = tensor_expressions(obs, colocated);
            EXPECT_TRUE(same_bits(p.cosines, r.cosines));
            EXPECT_TRUE(same_bits(p.target, r.target));
            EXPECT_TRUE(same_bits(p.radiance, r.radiance));
            EXPECT_TRUE(same_bits(p.rho_obs, r.rho_obs));
            EXPECT_TRUE(same_bits(p.dm_weight, r.dm_weight));
            EXPECT_TRUE(same_bits(p.terms.cos_h, colocated ? r.cosines.select(2, 0).contiguous()
                                                           : r.cosines.select(2, 2).contiguous()));
            // The edge values are there to be compared: masked negative pixels (-0 targets), zero and non-zero
            // DM weights, observations DM leaves out although valid.
            EXPECT_TRUE((torch::signbit(r.target) & (r.target == 0)).any().item<bool>());
            EXPECT_TRUE((r.dm_weight > 0).any().item<bool>());
            EXPECT_TRUE((obs.M & (r.dm_weight == 0)).any().item<bool>());
            ++cases;
          }
  EXPECT_EQ(cases, 48);
}

TEST(ObservationValues, EachFaultIsFoundWhereverItIs) {
  const auto clean = edge_observations(torch::kFloat32, 3, false, true, "full", 3);
  EXPECT_FALSE(den::observation_value_faults(clean).any());
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  for (int64_t point : {0L, 100L, clean.n_p() - 1}) {  // the first task, a middle one, the last remainder
    SCOPED_TRACE("point " + std::to_string(point));
    const int64_t j = clean.m() - 1;
    auto with = [&](const char* field, float value) {
      auto o = clean;
      o.I = clean.I.clone(), o.P = clean.P.clone(), o.L = clean.L.clone(), o.V = clean.V.clone();
      torch::Tensor t = std::string(field) == "I" ? o.I : std::string(field) == "P" ? o.P : std::string(field) == "L" ? o.L : o.V;
      if (t.dim() == 3) t[point][j][t.size(2) - 1] = value;
      else t[point][j] = value;
      return den::observation_value_faults(o);
    };
    auto f = with("I", nan);
    EXPECT_TRUE(f.I_not_finite && !f.P_not_finite && !f.L_not_finite && !f.L_negative && !f.V_not_finite);
    f = with("P", inf);
    EXPECT_TRUE(f.P_not_finite && !f.I_not_finite && !f.L_not_finite);
    f = with("L", -inf);
    EXPECT_TRUE(f.L_not_finite && f.L_negative && !f.I_not_finite && !f.P_not_finite);
    f = with("L", -1e-7f);
    EXPECT_TRUE(f.L_negative && !f.L_not_finite);
    f = with("V", 1.0f + 1e-6f);
    EXPECT_TRUE(f.V_outside_unit && !f.V_not_finite && !f.L_negative);
    f = with("V", nan);
    EXPECT_TRUE(f.V_not_finite && f.V_outside_unit);
    // and prepare refuses what validate refuses, naming the field
    auto o = clean;
    o.L = clean.L.clone();
    o.L[point][j][0] = -1.0f;
    try {
      (void)den::prepare(o, den::BrdfOptions().n_s(16).n_t(8));
      ADD_FAILURE() << "prepare accepted a negative irradiance";
    } catch (const c10::Error& e) {
      EXPECT_NE(std::string(e.what_without_backtrace()).find("L holds negative irradiance"), std::string::npos)
          << e.what_without_backtrace();
    }
  }
}

}  // namespace
