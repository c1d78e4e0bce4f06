// The encoder's float32 tanh (modules/detail/tanh_kernel.h): within 1 ulp of the correctly rounded value in the
// AVX2 clone and 2 in the baseline one, the special values, and the encoder's layers with it against float64.
#include "test_support.h"

#include <den/modules/detail/tanh_kernel.h>
#include <den/modules/encoder.h>
#include <den/modules/encoder_function.h>
#include <den/modules/kernel_isa.h>

#include <cmath>
#include <cstring>
#include <limits>

namespace {
/// A float's place in the ordered sequence of floats (adjacent floats differ by 1; -0 and +0 coincide).
int64_t float_order(float f) {
  int32_t i;
  std::memcpy(&i, &f, sizeof i);
  return i < 0 ? -static_cast<int64_t>(i & 0x7fffffff) : static_cast<int64_t>(i);
}

/// The largest distance in ulps from tanh rounded from double, over every 97th float of [0, 12], every float
/// within 20,000 of the branches' split (0.625) and of the clamp (10), and their negatives.
int64_t worst_ulps(double& worst_at) {
  std::vector<float> x;
  auto add = [&](uint32_t b) {
    float v;
    std::memcpy(&v, &b, sizeof v);
    x.push_back(v);
    x.push_back(-v);
  };
  for (uint32_t b = 0; b <= 0x41400000u; b += 97) add(b);  // 0x41400000: 12.0f
  for (const uint32_t edge : {0x3f200000u, 0x41200000u})  // 0.625f, 10.0f
    for (uint32_t b = edge - 20000; b <= edge + 20000; ++b) add(b);
  auto y = x;
  den::detail::tanh_in_place(y.data(), static_cast<int64_t>(y.size()));
  int64_t worst = 0;
  for (size_t i = 0; i < x.size(); ++i) {
    const auto ref = static_cast<float>(std::tanh(static_cast<double>(x[i])));
    const int64_t d = std::llabs(float_order(y[i]) - float_order(ref));
    if (d > worst) worst = d, worst_at = x[i];
  }
  return worst;
}
}  // namespace

TEST(TanhKernel, IsWithinOneUlpOfTheCorrectlyRoundedTanhWithFmaAndTwoWithout) {
  std::vector<den::KernelIsa> clones{den::KernelIsa::Baseline};
  if (den::cpu_has_avx2_fma()) clones.push_back(den::KernelIsa::Avx2Fma);
  for (auto isa : clones) {
    den::set_kernel_isa(isa);
    double at = 0;
    const int64_t ulps = worst_ulps(at);
    EXPECT_LE(ulps, isa == den::KernelIsa::Baseline ? 2 : 1) << den::kernel_isa_name(isa) << " clone: " << ulps << " ulps from tanh at x = " << at;
  }
  den::reset_kernel_isa();
}

TEST(TanhKernel, KeepsTheSpecialValuesAndTheSignOfZero) {
  const float inf = std::numeric_limits<float>::infinity();
  float v[] = {inf, -inf, std::numeric_limits<float>::quiet_NaN(), 0.0f, -0.0f, 1e-30f, -1e-42f, 9.5f, -30.0f};
  den::detail::tanh_in_place(v, 9);
  EXPECT_EQ(v[0], 1.0f);
  EXPECT_EQ(v[1], -1.0f);
  EXPECT_TRUE(std::isnan(v[2]));
  EXPECT_EQ(v[3], 0.0f);
  EXPECT_FALSE(std::signbit(v[3]));
  EXPECT_EQ(v[4], 0.0f);
  EXPECT_TRUE(std::signbit(v[4]));
  EXPECT_EQ(v[5], 1e-30f);    // tanh x = x below half an ulp of x^3 / 3
  EXPECT_EQ(v[6], -1e-42f);  // (a subnormal)
  EXPECT_EQ(v[7], 1.0f);  // tanh is 1 in float32 from 9.01 on
  EXPECT_EQ(v[8], -1.0f);
}

TEST(TanhKernel, TheEncoderInFloat32MatchesItsFloat64Forward) {
  torch::manual_seed(3);
  den::Encoder e{den::EncoderOptions(9)};
  const auto x = torch::randn({700, 9}, torch::kFloat64) * 3.0;  // pre-activations over tanh's whole range
  const auto p64 = e->layer_params();
  std::vector<torch::Tensor> p64d, p32;
  for (const auto& p : p64) p64d.push_back(p.detach().to(torch::kFloat64)), p32.push_back(p.detach().clone());
  torch::NoGradGuard no_grad;
  const auto y64 = den::encoder_layers(x, p64d);  // ATen's tanh in float64
  const auto y32 = den::encoder_layers(x.to(torch::kFloat32), p32);
  EXPECT_LT(den::test::relative_gap(y32.to(torch::kFloat64), y64), 1e-5);
}

TEST(TanhKernel, TheBackwardGivesAtensProductsToTheBit) {
  std::vector<den::KernelIsa> clones{den::KernelIsa::Baseline};
  if (den::cpu_has_avx2_fma()) clones.push_back(den::KernelIsa::Avx2Fma);
  auto gen = at::detail::createCPUGenerator(4);
  const auto a = torch::tanh(torch::randn({1001}, gen) * 2.0);  // 1001: the vector loops' tails too
  const auto g = torch::randn({1001}, gen);
  const auto expected = g * (1 - a * a);
  for (auto isa : clones) {
    den::set_kernel_isa(isa);
    auto ours = g.clone();
    den::detail::tanh_backward_in_place(ours.data_ptr<float>(), a.data_ptr<float>(), ours.numel());
    EXPECT_TRUE(torch::equal(ours, expected)) << den::kernel_isa_name(isa) << " clone: largest gap "
                                               << (ours - expected).abs().max().item<double>();
  }
  den::reset_kernel_isa();
}

TEST(TanhKernel, TheBiasAndTanhPassIsTheBiasAddThenTanhToTheBit) {
  std::vector<den::KernelIsa> clones{den::KernelIsa::Baseline};
  if (den::cpu_has_avx2_fma()) clones.push_back(den::KernelIsa::Avx2Fma);
  auto gen = at::detail::createCPUGenerator(6);
  const auto x = torch::randn({13, 37}, gen) * 4.0;  // 37 columns: the vector loop's tail on every row
  const auto b = torch::randn({37}, gen);
  for (auto isa : clones) {
    den::set_kernel_isa(isa);
    auto expected = (x + b).contiguous();
    den::detail::tanh_in_place(expected.data_ptr<float>(), expected.numel());
    auto ours = x.clone();
    den::detail::bias_tanh_in_place(ours.data_ptr<float>(), b.data_ptr<float>(), 13, 37);
    EXPECT_TRUE(torch::equal(ours, expected)) << den::kernel_isa_name(isa) << " clone: largest gap "
                                               << (ours - expected).abs().max().item<double>();
  }
  den::reset_kernel_isa();
}

TEST(TanhKernel, TheEncoderLayersAreAddmmAndTanhToTheBit) {
  // The layers' forward takes the GEMM alone, then bias and tanh in one pass: the values addmm and den's tanh give.
  torch::manual_seed(8);
  den::Encoder e{den::EncoderOptions(9)};
  const auto x = torch::randn({700, 9}) * 3.0;
  std::vector<torch::Tensor> p;
  for (const auto& t : e->layer_params()) p.push_back(t.detach().clone());
  for (size_t k = 1; k < p.size(); k += 2) p[k] = torch::randn_like(p[k]) * 0.5;  // the encoder starts them at 0
  torch::NoGradGuard no_grad;
  const auto ours = den::encoder_layers(x, p);
  // The reference in rows of the same blocks (the GEMM's rounding may depend on its row count).
  const int64_t block = den::encoder_block_rows(700);
  std::vector<torch::Tensor> rows;
  for (int64_t begin = 0; begin < 700; begin += block) {
    auto in = x.narrow(0, begin, std::min(block, 700 - begin)).contiguous();
    for (size_t k = 0; k < p.size(); k += 2) {
      auto out = torch::addmm(p[k + 1], in, p[k].t()).contiguous();
      if (k + 2 < p.size()) den::detail::tanh_in_place(out.data_ptr<float>(), out.numel());
      in = out;
    }
    rows.push_back(in);
  }
  const auto expected = torch::cat(rows);
  EXPECT_TRUE(torch::equal(ours, expected)) << "largest gap " << (ours - expected).abs().max().item<double>();
}
