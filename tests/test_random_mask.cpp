// The light hold-out's Bernoulli pattern (den/util/random_mask.h): its frequency, its independence across rows
// and columns, one generator draw per call, the same bits at any thread count, and its refusals.
#include "test_support.h"

#include <den/util/random_mask.h>

#include <ATen/CPUGeneratorImpl.h>

TEST(RandomMask, EntriesAreTrueWithTheFractionAsked) {
  auto gen = at::detail::createCPUGenerator(11);
  for (const double f : {0.5, 0.1, 0.9}) {
    const auto m = den::random_mask(1000, 1000, f, gen);
    // Binomial: 1e6 entries, standard deviation at most 5e-4; 6 of them.
    EXPECT_NEAR(m.to(torch::kFloat64).mean().item<double>(), f, 3e-3) << f;
    // No stripes: every column's and every row's rate within 5 standard deviations of 1000 entries.
    const double sd = std::sqrt(f * (1 - f) / 1000.0);
    const auto cols = m.to(torch::kFloat64).mean(0), rows = m.to(torch::kFloat64).mean(1);
    EXPECT_LT((cols - f).abs().max().item<double>(), 5.5 * sd) << f;
    EXPECT_LT((rows - f).abs().max().item<double>(), 5.5 * sd) << f;
    // Neighbours are independent: the rate of both of two horizontally adjacent entries is f^2.
    const auto both = (m.narrow(1, 0, 999) & m.narrow(1, 1, 999)).to(torch::kFloat64).mean().item<double>();
    EXPECT_NEAR(both, f * f, 4e-3) << f;
  }
  EXPECT_FALSE(den::random_mask(50, 50, 0.0, gen).any().item<bool>());
  EXPECT_TRUE(den::random_mask(50, 50, 1.0, gen).all().item<bool>());
  EXPECT_EQ(den::random_mask(0, 7, 0.5, gen).numel(), 0);
}

TEST(RandomMask, OneDrawPerCallAndTheSameBitsAtAnyThreadCount) {
  auto a = at::detail::createCPUGenerator(3), b = at::detail::createCPUGenerator(3);
  at::set_num_threads(1);
  const auto one = den::random_mask(1024, 84, 0.5, a);
  at::set_num_threads(2);
  const auto two = den::random_mask(1024, 84, 0.5, b);
  EXPECT_TRUE(torch::equal(one, two));
  // Both generators advanced by one 64-bit draw: their next draws agree with a third that drew one.
  auto c = at::detail::createCPUGenerator(3);
  at::check_generator<at::CPUGeneratorImpl>(c)->random64();
  const auto next = at::check_generator<at::CPUGeneratorImpl>(a)->random64();
  EXPECT_EQ(next, at::check_generator<at::CPUGeneratorImpl>(c)->random64());
  // The next call's pattern is another one.
  const auto again = den::random_mask(1024, 84, 0.5, b);
  EXPECT_FALSE(torch::equal(two, again));
  EXPECT_NEAR((two != again).to(torch::kFloat64).mean().item<double>(), 0.5, 0.02);
}

TEST(RandomMask, BadArgumentsAreRefusedByName) {
  auto gen = at::detail::createCPUGenerator(1);
  den::test::expect_error_with([&] { den::random_mask(4, 4, 1.5, gen); }, {"fraction", "[0, 1]"});
  den::test::expect_error_with([&] { den::random_mask(4, 4, std::nan(""), gen); }, {"fraction"});
  den::test::expect_error_with([&] { den::random_mask(-1, 4, 0.5, gen); }, {"rows", ">= 0"});
}
