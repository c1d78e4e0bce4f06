// The model type (den/model/tabulated_svbrdf.h): validated once, its derived tables follow B*, and the layers
// read it; den fit's defaults are the library's.
#include <gtest/gtest.h>

#include <den/brdf/microfacet.h>
#include <den/model/tabulated_svbrdf.h>
#include <den/modules/den.h>
#include <den/modules/layer_cases.h>
#include <den/modules/reprojection_function.h>
#include <den/train/app/run.h>

#include <cstdio>
#include <sstream>
#include <string>

namespace {

const den::BrdfOptions kSmall = den::BrdfOptions().n_s(16).n_t(8);

// k_s and Lambda of `B` computed afresh (what the model's cache must equal).
den::ShadowTables fresh(const torch::Tensor& B, const den::BrdfOptions& o) {
  return den::shadow_tables(B.narrow(0, 0, o.n_s()), den::make_brdf_tables(o.n_s(), o.n_t(), B.scalar_type()));
}

TEST(TabulatedSvbrdf, DerivedTablesFollowAnInPlaceChangeOfB) {
  auto c = den::random_layer_case(4, 3, 3, 3, kSmall, torch::kFloat64, 2);
  auto B = c.B.clone();
  const den::TabulatedSvbrdf model(B, c.f0, kSmall);
  EXPECT_TRUE(torch::equal(model.shadow().lambda, fresh(B, kSmall).lambda));
  const auto before = model.shadow().lambda.clone();
  B.narrow(0, 0, kSmall.n_s()).mul_(3.0).add_(0.5);  // an optimiser step, in place
  EXPECT_FALSE(torch::equal(model.shadow().lambda, before));
  EXPECT_TRUE(torch::equal(model.shadow().lambda, fresh(B, kSmall).lambda));
  EXPECT_TRUE(torch::equal(model.shadow().ks, fresh(B, kSmall).ks));
  // The layers read the current tables: RP of the model equals the reference at the new B.
  auto obs = den::prepare(c.obs, kSmall);
  auto ref = den::render(c.z, den::eval_bases(den::TabulatedSvbrdf(B.clone(), c.f0, kSmall), obs.terms), obs.radiance);
  EXPECT_LT((den::reprojection(c.z, model, obs) - ref).abs().max().item<double>(), 1e-12);
}

TEST(TabulatedSvbrdf, ALayersModelFollowsItsParameterThroughDtypeCopyAndLoad) {
  den::ReProjection rp(den::TabulatedSvbrdf::neutral(3, 3, kSmall));
  EXPECT_EQ(rp->svbrdf().dtype(), torch::kFloat32);
  EXPECT_EQ(rp->svbrdf().shadow().lambda.scalar_type(), torch::kFloat32);
  rp->to(torch::kFloat64);
  EXPECT_EQ(rp->svbrdf().dtype(), torch::kFloat64);
  EXPECT_EQ(rp->svbrdf().shadow().lambda.scalar_type(), torch::kFloat64);
  EXPECT_EQ(rp->svbrdf().f0().scalar_type(), torch::kFloat64);
  auto c = den::random_layer_case(4, 3, 3, 3, kSmall, torch::kFloat64, 3);
  rp->set_basis(c.B);  // a copy into the parameter
  EXPECT_TRUE(torch::equal(rp->svbrdf().basis(), c.B));
  EXPECT_TRUE(torch::equal(rp->svbrdf().shadow().lambda, fresh(c.B, kSmall).lambda));
  // A load (as from a checkpoint) into a layer whose model has built its tables already.
  torch::serialize::OutputArchive out;
  rp->save(out);
  std::ostringstream bytes;
  out.save_to(bytes);
  den::ReProjection loaded(den::TabulatedSvbrdf::neutral(3, 3, kSmall));
  loaded->to(torch::kFloat64);
  const auto start = loaded->svbrdf().shadow().lambda.clone();  // the neutral start's tables
  torch::serialize::InputArchive in;
  std::istringstream read(bytes.str());
  in.load_from(read);
  loaded->load(in);
  EXPECT_FALSE(torch::equal(loaded->svbrdf().shadow().lambda, start));
  EXPECT_TRUE(torch::equal(loaded->svbrdf().shadow().lambda, fresh(c.B, kSmall).lambda));
}

TEST(TabulatedSvbrdf, SnapshotSharesNothing) {
  auto c = den::random_layer_case(4, 3, 3, 3, kSmall, torch::kFloat64, 4);
  auto B = c.B.clone();
  const den::TabulatedSvbrdf model(B, c.f0, kSmall);
  const auto copy = model.snapshot(torch::kFloat32);
  B.mul_(2.0);
  EXPECT_EQ(copy.dtype(), torch::kFloat32);
  EXPECT_LT((copy.basis().to(torch::kFloat64) - c.B).abs().max().item<double>(), 1e-6);
  EXPECT_TRUE(torch::equal(copy.shadow().lambda, fresh(copy.basis(), kSmall).lambda));
}

TEST(TabulatedSvbrdf, RefusesAnIntegerTableAnInfiniteOneAndAnotherNs) {
  auto c = den::random_layer_case(4, 3, 3, 3, kSmall, torch::kFloat64, 5);
  EXPECT_THROW(den::TabulatedSvbrdf(c.B.to(torch::kInt32), c.f0, kSmall), c10::Error);
  auto bad = c.B.clone();
  bad[2][1][0] = std::numeric_limits<double>::infinity();
  EXPECT_THROW(den::TabulatedSvbrdf(bad, c.f0, kSmall), c10::Error);
  EXPECT_THROW(den::TabulatedSvbrdf(c.B, c.f0, den::BrdfOptions(kSmall).n_s(20)), c10::Error);
  EXPECT_NO_THROW(den::TabulatedSvbrdf(c.B, 0.04, kSmall));  // one F0 for every basis
  EXPECT_EQ(den::TabulatedSvbrdf(c.B, 0.04, kSmall).f0().size(0), 3);
}

#ifdef DEN_CLI_PATH
// `den fit --help` prints the defaults it uses; each must be the library's (one source: the CLI reads them).
std::string help_line(const std::string& help, const std::string& flag) {
  const auto at = help.find("  " + flag + " ");
  if (at == std::string::npos) return "";
  return help.substr(at, help.find('\n', at) - at);
}

// CLI11 prints a default as "=<value>" after the option's type.
std::string shown(double v) {
  std::ostringstream os;
  os << v;
  return "=" + os.str();
}

bool shows(const std::string& line, const std::string& text) {
  const auto at = line.find(text);
  if (at == std::string::npos) return false;
  const auto end = at + text.size();
  return end == line.size() || line[end] == ' ';  // the whole value: =0.5 is not =0.55
}

TEST(Defaults, DenFitShowsTheLibrarysDefaults) {
  std::string help;
  FILE* p = ::popen((std::string(DEN_CLI_PATH) + " fit --help").c_str(), "r");
  ASSERT_NE(p, nullptr);
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) help.append(buf, n);
  ASSERT_EQ(::pclose(p), 0);
  const den::RunOptions run;
  const auto& t = run.trainer();
  const std::vector<std::pair<std::string, double>> expected = {
      {"--epochs", static_cast<double>(t.epochs())},  {"--seconds", t.seconds()},
      {"--light-holdout", t.light_holdout()},         {"--batch-size", static_cast<double>(t.batch_size())},
      {"--lr", t.lr()},                               {"--lr-basis", t.lr_basis()},
      {"--test-images", static_cast<double>(run.test_stride())},
      {"--n-s", static_cast<double>(run.brdf().n_s())}};
  for (const auto& [flag, value] : expected) {
    const auto line = help_line(help, flag);
    ASSERT_FALSE(line.empty()) << flag << " not in den fit --help";
    EXPECT_TRUE(shows(line, shown(value))) << flag << ": expected " << shown(value) << " in: " << line;
  }
}
#endif

}  // namespace
