// Per-point normal equations under fixed bases (modules/basis_normal_equations.h) against the products of each
// basis's rendering formed from the reference basis evaluation (eval_bases), for every model variant.
#include <gtest/gtest.h>

#include "test_support.h"

#include <den/brdf/microfacet.h>
#include <den/modules/basis_normal_equations.h>
#include <den/modules/layer_cases.h>

using den::test::relative_gap;

TEST(BasisNormalEquations, MatchTheProductsOfEachBasissRenderingOverAllAndValidationImages) {
  const den::BrdfOptions variants[4] = {den::BrdfOptions().n_s(16).n_t(8), den::BrdfOptions().n_s(16).shadowing(false),
                                        den::BrdfOptions().n_s(16).n_t(8).fresnel(false),
                                        den::BrdfOptions().n_s(16).n_t(8).colocated(true)};
  const char* names[4] = {"default", "no shadowing", "no Fresnel", "co-located"};
  for (int v = 0; v < 4; ++v) {
    const auto& brdf = variants[v];
    for (int64_t C : {1, 3}) {
      auto c = den::random_layer_case(23, 10, 4, C, brdf, torch::kFloat64, 17 + C);
      c.obs.L = c.obs.L.expand_as(c.obs.I).clone();
      c.obs.L.narrow(1, 2, 1).zero_();  // valid, unlit: R = 0, the pixel still counts in c
      const auto obs = den::prepare(c.obs, c.brdf, c.name);
      ASSERT_GT((~obs.mask).sum().item<int64_t>(), 0) << "the case has no masked observation";
      const den::TabulatedSvbrdf model(c.B, c.f0, c.brdf, c.name);
      auto validation = torch::zeros({obs.m()});
      validation.index_put_({torch::tensor({1, 4, 7})}, 1.0);
      const auto ne = den::basis_normal_equations(model, obs, validation);

      // The reference: R [n_p, n_c, m C] from eval_bases, its products over all images and the validation ones.
      const int64_t n_p = obs.n_p(), m = obs.m(), n_c = model.n_c();
      const auto rho = den::eval_bases(model, obs.terms);  // [n_p, m, n_c, C]
      const auto R = (rho * obs.radiance.unsqueeze(2)).permute({0, 2, 1, 3}).reshape({n_p, n_c, m * C});
      const auto I = obs.target.reshape({n_p, m * C});
      const auto w = validation.to(torch::kFloat64).view({m, 1}).expand({m, C}).reshape({1, m * C});
      for (int split = 0; split < 2; ++split) {
        const auto Rw = split ? R * w.unsqueeze(0) : R;
        const auto Iw = split ? I * w : I;
        const auto& got = split ? ne.validation : ne.all;
        const std::string what = std::string(names[v]) + ", C " + std::to_string(C) +
                                 (split ? ", validation" : ", all");
        EXPECT_LE(relative_gap(got.H, torch::bmm(Rw, R.transpose(1, 2))), 1e-12) << what << ": H";
        EXPECT_LE(relative_gap(got.g, torch::bmm(Rw, I.unsqueeze(2)).squeeze(2)), 1e-12) << what << ": g";
        EXPECT_LE(relative_gap(got.c, (Iw * I).sum(1)), 1e-12) << what << ": c";
      }
    }
  }
  // No validation columns: the split is left undefined.
  const auto c = den::random_layer_case(5, 4, 2, 3, den::BrdfOptions().n_s(16).n_t(8), torch::kFloat64, 3);
  const auto ne = den::basis_normal_equations(den::TabulatedSvbrdf(c.B, c.f0, c.brdf, c.name),
                                              den::prepare(c.obs, c.brdf, c.name));
  EXPECT_TRUE(ne.all.H.defined());
  EXPECT_FALSE(ne.validation.H.defined());
}
