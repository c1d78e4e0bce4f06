// gather_rows: several tensors' rows at the same indices in one pass, and PreparedObservations::select built on
// it (a training batch's gather). Both must equal index_select on every tensor, bit for bit.
#include "test_support.h"

#include <den/data/geometry.h>
#include <den/util/gather_rows.h>

#include <ATen/Parallel.h>

namespace {

TEST(GatherRows, EqualsIndexSelectForEveryDtypeShapeAndLayout) {
  torch::manual_seed(7);
  const int64_t n = 300;
  const std::vector<torch::Tensor> sources{
      torch::randn({n}),                                   // 1-d float
      torch::randn({n, 84}, torch::kFloat64),              // [n, m] double
      torch::randn({n, 84, 3}),                            // [n, m, C]
      torch::rand({n, 5}) < 0.5,                           // bool
      torch::randint(0, 90, {n, 84}, torch::kInt64),       // lookup indices
      torch::randn({7, n}).t(),                            // not contiguous: through index_select
      torch::Tensor(),                                     // undefined stays undefined
      torch::randn({n, 0}),                                // rows of zero bytes
  };
  // Repeats, the ends, and enough rows that the parallel loop splits them at 2 threads.
  auto rows = torch::cat({torch::randint(0, n, {1000}, torch::kInt64), torch::tensor({int64_t(0), n - 1, int64_t(0)}, torch::kInt64)});
  const int threads_before = at::get_num_threads();
  for (int threads : {1, 2}) {
    at::set_num_threads(threads);
    const auto out = den::gather_rows(sources, rows);
    ASSERT_EQ(out.size(), sources.size());
    for (size_t t = 0; t < sources.size(); ++t) {
      SCOPED_TRACE("source " + std::to_string(t) + ", threads " + std::to_string(threads));
      if (!sources[t].defined()) {
        EXPECT_FALSE(out[t].defined());
        continue;
      }
      const auto expected = sources[t].index_select(0, rows);
      EXPECT_EQ(out[t].scalar_type(), expected.scalar_type());
      EXPECT_EQ(out[t].sizes(), expected.sizes());
      EXPECT_TRUE(out[t].is_contiguous());
      EXPECT_TRUE(torch::equal(out[t], expected));
    }
  }
  at::set_num_threads(threads_before);
  // int32 indices are taken as index_select takes them; no rows gives empty tensors.
  const auto small = den::gather_rows({sources[2]}, rows.to(torch::kInt32));
  EXPECT_TRUE(torch::equal(small[0], sources[2].index_select(0, rows)));
  const auto none = den::gather_rows({sources[2]}, torch::empty({0}, torch::kInt64));
  EXPECT_EQ(none[0].sizes(), (std::vector<int64_t>{0, 84, 3}));
}

TEST(GatherRows, RefusesIndicesOutOfRangeMismatchedSourcesAndBadIndexTensors) {
  const auto a = torch::zeros({10, 4}), b = torch::zeros({9, 4});
  using den::test::expect_error_with;
  expect_error_with([&] { den::gather_rows({a}, torch::tensor({0, 10}, torch::kInt64)); },
                    {"rows holds indices in [0, 10]", "expected [0, 10)"});
  expect_error_with([&] { den::gather_rows({a}, torch::tensor({-1, 3}, torch::kInt64)); }, {"[-1, 3]"});
  expect_error_with([&] { den::gather_rows({a, b}, torch::tensor({0}, torch::kInt64)); },
                    {"source 1 has 9 rows", "the same n"});
  expect_error_with([&] { den::gather_rows({a}, torch::zeros({2, 2}, torch::kInt64)); }, {"1-d index tensor"});
  expect_error_with([&] { den::gather_rows({a}, torch::zeros({2})); }, {"int64 or int32", "Float"});
  expect_error_with([&] { den::gather_rows({torch::tensor(1.0)}, torch::zeros({1}, torch::kInt64)); }, {"0-d"});
}

TEST(PreparedSelect, EveryFieldEqualsIndexSelectOfItsRows) {
  torch::manual_seed(5);
  const int64_t n_p = 50, m = 16;
  auto f32 = torch::kFloat32;
  auto unit = [&](torch::Tensor v) {
    return torch::nn::functional::normalize(v, torch::nn::functional::NormalizeFuncOptions().dim(2));
  };
  auto n = unit(torch::randn({n_p, 1, 3}, f32) * 0.2 + torch::tensor({0.0f, 0.0f, 1.0f}));
  auto dirs = [&] { return unit(torch::randn({n_p, m, 3}, f32) * 0.5 + torch::tensor({0.0f, 0.0f, 1.0f})); };
  den::Observations obs;
  obs.P = den::cosines_from_directions(n, dirs(), dirs());
  obs.I = torch::rand({n_p, m, 3}, f32);
  obs.L = torch::full({n_p, m, 3}, 1.5, f32);
  obs.M = torch::rand({n_p, m}) < 0.7;
  const auto p = den::test::prepared(obs);
  const auto rows = torch::randint(0, n_p, {70}, torch::kInt64);
  const auto s = p.select(rows);
  const auto before = den::observation_fields(p), after = den::observation_fields(s);
  ASSERT_EQ(after.size(), before.size());
  ASSERT_GE(before.size(), size_t(10));  // the values, the mask and the terms' lookups
  for (size_t f = 0; f < before.size(); ++f) {
    SCOPED_TRACE(before[f].first);
    EXPECT_EQ(after[f].first, before[f].first);
    EXPECT_TRUE(torch::equal(after[f].second, before[f].second.index_select(0, rows)));
  }
  EXPECT_EQ(s.terms.options.n_s(), p.terms.options.n_s());
  EXPECT_EQ(s.terms.options.shadowing(), p.terms.options.shadowing());
  EXPECT_EQ(s.terms.options.colocated(), p.terms.options.colocated());
}

}  // namespace
