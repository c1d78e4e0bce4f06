// den::limit_blas_threads (den/util/blas.h) sets OpenBLAS's own pool, and BLAS results stay right at one thread.
#include <gtest/gtest.h>

#include <den/util/blas.h>

#include <torch/torch.h>

#include <dlfcn.h>

TEST(BlasThreads, LimitSetsOpenBlasPool) {
  using GetThreads = int (*)();
  auto get = reinterpret_cast<GetThreads>(dlsym(RTLD_DEFAULT, "openblas_get_num_threads"));
  // den's BLAS is always OpenBLAS (libtorch-dev and libopenblas0-pthread): a process without it is a broken build.
  ASSERT_NE(get, nullptr) << "this process has no OpenBLAS (openblas_get_num_threads not found)";
  const int before = get();
  ASSERT_TRUE(den::limit_blas_threads(1));
  EXPECT_EQ(get(), 1);
  auto a = torch::rand({300, 200}, torch::kFloat64), b = torch::rand({200, 100}, torch::kFloat64);
  auto one = a.mm(b);
  ASSERT_TRUE(den::limit_blas_threads(2));
  EXPECT_EQ(get(), 2);
  // Another blocking may round differently, not more.
  EXPECT_TRUE(torch::allclose(one, a.mm(b), 1e-13, 1e-12));
  EXPECT_TRUE(den::limit_blas_threads(0));  // below 1: one thread
  EXPECT_EQ(get(), 1);
  den::limit_blas_threads(before);
}
