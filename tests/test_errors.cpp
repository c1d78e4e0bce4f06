// Bad input raises c10::Error, and the message names the argument and what was expected (a shape, a dtype, a
// range).
#include <gtest/gtest.h>

#include <den/brdf/microfacet.h>
#include <den/brdf/ndf_table.h>
#include <den/brdf/shadowing.h>
#include <den/data/observations.h>
#include <den/model/tabulated_svbrdf.h>
#include <den/modules/den.h>
#include <den/modules/distance_measure_function.h>
#include <den/modules/layer_cases.h>
#include <den/modules/reprojection_function.h>

#include <cstdio>
#include <cstdlib>
#include <functional>
#include <limits>
#include <regex>
#include <string>
#include <vector>

namespace {

// `arg` appears as a whole word (not inside another identifier) and every hint appears verbatim.
::testing::AssertionResult message_names(const std::string& msg, const std::string& arg,
                                         const std::vector<std::string>& hints) {
  const std::regex word("(^|[^A-Za-z0-9_])" + arg + "([^A-Za-z0-9_]|$)");
  if (!std::regex_search(msg, word))
    return ::testing::AssertionFailure() << "message does not name '" << arg << "': " << msg;
  for (const auto& h : hints)
    if (msg.find(h) == std::string::npos)
      return ::testing::AssertionFailure() << "message lacks '" << h << "': " << msg;
  return ::testing::AssertionSuccess();
}

// EXPECT_THROW of c10::Error, then the message check on the same call.
void expect_den_error(const std::function<void()>& f, const std::string& arg, const std::vector<std::string>& hints,
                      const char* file, int line) {
  ::testing::ScopedTrace trace(file, line, "expected a c10::Error naming " + arg);
  EXPECT_THROW(f(), c10::Error);
  try {
    f();
  } catch (const c10::Error& e) {
    EXPECT_TRUE(message_names(e.what_without_backtrace(), arg, hints));
    if (std::getenv("DEN_PRINT_ERRORS")) std::printf("[ message ] %s\n", e.what_without_backtrace());
  }
}
#define EXPECT_DEN_ERROR(stmt, arg, ...) \
  expect_den_error([&] { (void)(stmt); }, arg, std::vector<std::string>{__VA_ARGS__}, __FILE__, __LINE__)

const den::BrdfOptions kSmall = den::BrdfOptions().n_s(16).n_t(8);

den::LayerCase good_case() { return den::random_layer_case(6, 5, 3, 3, kSmall, torch::kFloat64, 1); }

// validate and prepare both reject `obs` naming `arg` and the hints.
#define EXPECT_OBS_ERROR(obs, arg, ...)                                      \
  do {                                                                       \
    EXPECT_DEN_ERROR(den::validate(obs), arg, __VA_ARGS__);                  \
    EXPECT_DEN_ERROR(den::prepare(obs, kSmall), arg, __VA_ARGS__);           \
  } while (0)

TEST(ErrorHelper, RequiresTheNameAsAWord) {
  // The check itself: "I" inside "Inf" or "If" does not count as naming I.
  EXPECT_FALSE(message_names("observations: P holds Inf values", "I", {}));
  EXPECT_TRUE(message_names("observations: I has shape [2]; expected [n_p, m, C]", "I", {"[n_p, m"}));
  EXPECT_FALSE(message_names("I has shape [2]", "I", {"[n_p, m"}));
  EXPECT_FALSE(message_names("n_s2 must be >= 2", "n_s", {}));
}

TEST(ErrorObservations, GoodInputIsAccepted) {
  auto c = good_case();
  EXPECT_NO_THROW(den::validate(c.obs));
  EXPECT_NO_THROW(den::prepare(c.obs, kSmall));
  auto o = c.obs;
  o.L = torch::ones({1, 1, 3}, torch::kFloat64);  // broadcastable irradiance
  EXPECT_NO_THROW(den::prepare(o, kSmall));
}

TEST(ErrorObservations, ITwoDimensional) {
  auto o = good_case().obs;
  o.I = o.I.select(2, 0);
  EXPECT_OBS_ERROR(o, "I", "[n_p, m, C]");
}

TEST(ErrorObservations, ITwoChannels) {
  auto o = good_case().obs;
  o.I = o.I.narrow(2, 0, 2);
  o.L = o.L.narrow(2, 0, 2);
  EXPECT_OBS_ERROR(o, "I", "[n_p, m, C]", "C = 1 or 3");
}

TEST(ErrorObservations, PThreeColumns) {
  auto o = good_case().obs;
  o.P = o.P.narrow(2, 0, 3);
  EXPECT_OBS_ERROR(o, "P", "[6, 5, 4]");
}

TEST(ErrorObservations, PWrongPointCount) {
  auto o = good_case().obs;
  o.P = o.P.narrow(0, 0, 4);
  EXPECT_OBS_ERROR(o, "P", "[6, 5, 4]");
}

TEST(ErrorObservations, MNotBool) {
  auto o = good_case().obs;
  o.M = o.M.to(torch::kFloat64);
  EXPECT_OBS_ERROR(o, "M", "bool [6, 5]");
}

TEST(ErrorObservations, MWrongSize) {
  auto o = good_case().obs;
  o.M = o.M.narrow(1, 0, 4);
  EXPECT_OBS_ERROR(o, "M", "[6, 5]");
  o = good_case().obs;
  o.M = o.M.unsqueeze(-1);
  EXPECT_OBS_ERROR(o, "M", "[6, 5]");
}

TEST(ErrorObservations, LNotBroadcastable) {
  auto o = good_case().obs;
  o.L = torch::ones({6, 4, 3}, torch::kFloat64);
  EXPECT_OBS_ERROR(o, "L", "broadcastable to [6, 5, 3]");
  o.L = torch::ones({2, 6, 5, 3}, torch::kFloat64);
  EXPECT_OBS_ERROR(o, "L", "broadcastable to [6, 5, 3]");
}

TEST(ErrorObservations, LNegative) {
  auto o = good_case().obs;
  o.L = -o.L;
  EXPECT_OBS_ERROR(o, "L", "L >= 0");
}

TEST(ErrorObservations, IntegerI) {
  auto o = good_case().obs;
  o.I = (o.I * 100).to(torch::kInt32);
  EXPECT_OBS_ERROR(o, "I", "float32 or float64");
}

TEST(ErrorObservations, Float32PWithFloat64I) {
  auto o = good_case().obs;
  o.P = o.P.to(torch::kFloat32);
  EXPECT_OBS_ERROR(o, "P", "same dtype");
}

TEST(ErrorObservations, NanAndInf) {
  for (double bad : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                     -std::numeric_limits<double>::infinity()}) {
    SCOPED_TRACE(bad);
    auto o = good_case().obs;
    o.I[2][3][1] = bad;
    EXPECT_OBS_ERROR(o, "I", "NaN or Inf", "[6, 5, 3]");
    o = good_case().obs;
    o.P[0][4][2] = bad;
    EXPECT_OBS_ERROR(o, "P", "NaN or Inf", "[6, 5, 4]");
    o = good_case().obs;
    o.L[5][0][0] = bad;
    EXPECT_OBS_ERROR(o, "L", "NaN or Inf", "[6, 5, 3]");
  }
}

TEST(ErrorTableSize, NsBelowTwo) {
  EXPECT_DEN_ERROR(den::ndf_sample_angles(1), "n_s", ">= 2");
  EXPECT_DEN_ERROR(den::ndf_sample_angles(0), "n_s", ">= 2");
  EXPECT_DEN_ERROR(den::make_brdf_tables(1, 8), "n_s", ">= 2");
  EXPECT_DEN_ERROR(den::make_brdf_tables(8, 1), "n_t", ">= 2");
  EXPECT_DEN_ERROR(den::specular_weights(1), "n_s", ">= 2");
  auto o = good_case().obs;
  EXPECT_DEN_ERROR(den::prepare(o, den::BrdfOptions().n_s(1)), "n_s", ">= 2");
  EXPECT_DEN_ERROR(den::prepare(o, den::BrdfOptions().n_t(1)), "n_t", ">= 2");
  EXPECT_DEN_ERROR(den::ReProjection(den::TabulatedSvbrdf::neutral(3, 3, den::BrdfOptions().n_s(1))), "n_s", ">= 2");
  EXPECT_DEN_ERROR(den::DistanceMeasure(den::TabulatedSvbrdf::neutral(3, 3, den::BrdfOptions().n_s(1))), "n_s",
                   ">= 2");
  EXPECT_DEN_ERROR(den::Den(den::TabulatedSvbrdf::neutral(3, 3, den::BrdfOptions().n_s(1))), "n_s", ">= 2");
}

// A prepared case for the layer-level checks.
struct Layer {
  den::LayerCase c = good_case();
  den::PreparedObservations obs = den::prepare(c.obs, kSmall);
  den::TabulatedSvbrdf model = den::TabulatedSvbrdf(c.B, c.f0, kSmall);
};

TEST(ErrorLayers, GoodInputIsAccepted) {
  Layer l;
  EXPECT_NO_THROW(den::reprojection(l.c.z, l.model, l.obs));
  EXPECT_NO_THROW(den::distance_measure_layer(l.model, l.obs));
}

TEST(ErrorLayers, BWrongFirstDimension) {
  Layer l;
  auto B = l.c.B.narrow(0, 0, kSmall.n_s());  // n_s rows instead of n_s + 1
  EXPECT_DEN_ERROR(den::TabulatedSvbrdf(B, l.c.f0, kSmall), "B", "[n_s + 1, n_c, C]", "17");
  EXPECT_DEN_ERROR(den::reprojection(l.c.z, B, l.model, l.obs), "B", "[n_s + 1, n_c, C]", "17");
  EXPECT_DEN_ERROR(den::distance_measure_layer(B, l.model, l.obs), "B", "[n_s + 1, n_c, C]", "17");
  EXPECT_DEN_ERROR(den::eval_bases(B, l.model, l.obs.terms), "B", "[n_s + 1, n_c, C]", "17");
  den::ReProjection rp(den::TabulatedSvbrdf::neutral(3, 3, kSmall));
  EXPECT_DEN_ERROR(rp->set_basis(B), "B", "[n_s + 1, n_c, C]");
  den::DistanceMeasure dm(den::TabulatedSvbrdf::neutral(3, 3, kSmall));
  EXPECT_DEN_ERROR(dm->copy_from(B), "B", "[n_s + 1, n_c, C]");
  EXPECT_DEN_ERROR(dm->forward(l.obs, B), "B", "[n_s + 1, n_c, C]");
}

TEST(ErrorLayers, BNotFiniteInSetBasis) {
  Layer l;
  auto B = l.c.B.clone();
  B[3][1][0] = std::numeric_limits<double>::quiet_NaN();
  den::ReProjection rp(den::TabulatedSvbrdf::neutral(3, 3, kSmall));
  EXPECT_DEN_ERROR(rp->set_basis(B), "B", "NaN or Inf");
}

TEST(ErrorLayers, ZWrongNc) {
  Layer l;
  auto z = l.c.z.narrow(1, 0, 2);
  EXPECT_DEN_ERROR(den::reprojection(z, l.model, l.obs), "z", "[n_p, n_c]", "[6, 2]");
  den::ReProjection rp(den::TabulatedSvbrdf::neutral(3, 3, kSmall));
  rp->to(torch::kFloat64);
  EXPECT_DEN_ERROR(rp->forward(z, l.obs), "z", "[n_p, n_c]");
  EXPECT_DEN_ERROR(rp->forward(l.c.z.narrow(0, 0, 5), l.obs), "z", "[n_p, n_c]");  // n_p mismatch
}

TEST(ErrorLayers, ZWrongDtype) {
  Layer l;
  EXPECT_DEN_ERROR(den::reprojection(l.c.z.to(torch::kFloat32), l.model, l.obs), "z", "same dtype");
}

TEST(ErrorLayers, RadianceWrongShape) {
  Layer l;
  auto obs = l.obs;
  obs.radiance = obs.radiance.narrow(2, 0, 1);
  EXPECT_DEN_ERROR(den::reprojection(l.c.z, l.model, obs), "radiance", "[n_p, m, C]");
}

TEST(ErrorLayers, F0WrongLength) {
  Layer l;
  // F0 travels inside the model, which is validated once: the layers never see a wrong one.
  auto f0 = l.c.f0.narrow(0, 0, 2);
  EXPECT_DEN_ERROR(den::TabulatedSvbrdf(l.c.B, f0, kSmall), "F0", "[n_c]", "[3]");
  EXPECT_DEN_ERROR(den::check_basis(l.c.B, f0, kSmall), "F0", "[n_c]", "[3]");
}

TEST(ErrorLayers, ObservationsPreparedForOtherOptions) {
  // A lookup built for one grid indexing a table of another would read past its end: refused, naming the
  // options on both sides.
  Layer l;
  const den::TabulatedSvbrdf finer(l.c.B, l.c.f0, den::BrdfOptions(kSmall).n_t(16));
  EXPECT_DEN_ERROR(den::reprojection(l.c.z, finer, l.obs), "n_t", "prepared for", "n_t 8", "n_t 16");
  EXPECT_DEN_ERROR(den::distance_measure_layer(finer, l.obs), "n_t", "prepared for", "n_t 8", "n_t 16");
  EXPECT_DEN_ERROR(den::eval_bases(finer, l.obs.terms), "n_t", "n_t 8", "n_t 16");
  const den::TabulatedSvbrdf unshadowed(l.c.B, l.c.f0, den::BrdfOptions(kSmall).shadowing(false));
  EXPECT_DEN_ERROR(den::reprojection(l.c.z, unshadowed, l.obs), "shadowing", "shadowing on", "shadowing off");
  den::ReProjection rp(den::TabulatedSvbrdf::neutral(3, 3, den::BrdfOptions(kSmall).n_t(16)));
  rp->to(torch::kFloat64);
  EXPECT_DEN_ERROR(rp->forward(l.c.z, l.obs), "n_t", "prepared for");
}

TEST(ErrorLayers, ShadowTableOfWrongSize) {
  Layer l;
  EXPECT_DEN_ERROR(den::shadowing(torch::ones({4}, torch::kFloat64), l.c.B,
                                  den::make_brdf_tables(kSmall.n_s(), kSmall.n_t(), torch::kFloat64)), "D", "[n_s, n_c, C]");
}

TEST(ErrorColocated, OneColumnPWithoutColocated) {
  auto o = good_case().obs;
  o.P = o.P.narrow(2, 0, 1);
  EXPECT_NO_THROW(den::validate(o));  // one column is a valid layout, for a co-located capture
  EXPECT_NO_THROW(den::prepare(o, den::BrdfOptions(kSmall).colocated(true)));
  EXPECT_DEN_ERROR(den::prepare(o, kSmall), "P", "colocated");
  EXPECT_DEN_ERROR(den::make_observation_terms(o.P, kSmall), "P", "colocated");
}

}  // namespace

namespace {
TEST(ErrorLayers, NanInBOrZIsRefusedByTheLayers) {
  auto c = den::random_layer_case(4, 3, 2, 3, den::BrdfOptions().n_s(8).n_t(4), torch::kFloat64, 1);
  auto obs = den::prepare(c.obs, c.brdf);
  const den::TabulatedSvbrdf model(c.B, c.f0, c.brdf);
  auto B = c.B.clone();
  B[0][0][0] = std::numeric_limits<double>::quiet_NaN();
  auto expect_names = [](const std::function<void()>& f, const std::string& name) {
    try {
      f();
      ADD_FAILURE() << "no error for NaN in " << name;
    } catch (const c10::Error& e) {
      EXPECT_NE(std::string(e.what_without_backtrace()).find(name + " "), std::string::npos) << e.what();
    }
  };
  expect_names([&] { den::TabulatedSvbrdf(B, c.f0, c.brdf); }, "B");
  expect_names([&] { den::reprojection(c.z, B, model, obs); }, "B");
  expect_names([&] { den::distance_measure_layer(B, model, obs); }, "B");
  // A model whose table became NaN in place (a diverged optimiser step) refuses at its next use.
  auto B_live = c.B.clone();
  const den::TabulatedSvbrdf live(B_live, c.f0, c.brdf);
  B_live[0][0][0] = std::numeric_limits<double>::quiet_NaN();
  expect_names([&] { den::reprojection(c.z, live, obs); }, "B");
  auto z = c.z.clone();
  z[0][0] = std::numeric_limits<double>::infinity();
  expect_names([&] { den::reprojection(z, model, obs); }, "z");
}
}  // namespace
