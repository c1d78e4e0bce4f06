// den's CPU allocator (den/util/allocator.h): large tensors from reusable 2 MB-aligned blocks, small ones from
// the allocator it replaced, the same values either way. Each test runs in its own process (CTest), so installing
// it here changes nothing for the others.
#include <den/util/allocator.h>
#include <den/util/memory.h>

#include <c10/core/CPUAllocator.h>
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cstdint>

namespace {
constexpr int64_t kLarge = 3 << 20;  // 12 MiB of float32: a large block
constexpr uintptr_t kTwoMb = uintptr_t(2) << 20;
}  // namespace

TEST(Allocator, LargeBlocksAreAlignedAndReusedAfterTheyAreFreed) {
  ASSERT_TRUE(den::tune_allocator());
  const auto before = den::large_block_stats();
  void* first = nullptr;
  {
    auto t = torch::empty({kLarge}, torch::kFloat32);
    first = t.data_ptr();
    EXPECT_EQ(reinterpret_cast<uintptr_t>(first) % kTwoMb, 0u);
    EXPECT_EQ(den::large_block_stats().mapped_blocks, before.mapped_blocks + 1);
    EXPECT_GE(den::large_block_stats().live_bytes, before.live_bytes + 4 * kLarge);
  }
  EXPECT_GE(den::large_block_stats().cached_bytes, before.cached_bytes + 4 * kLarge);
  // A request a little smaller is served by the freed block (best fit within a quarter above it).
  auto again = torch::empty({kLarge - 1000}, torch::kFloat32);
  EXPECT_EQ(again.data_ptr(), first);
  EXPECT_EQ(den::large_block_stats().reused_blocks, before.reused_blocks + 1);
  EXPECT_EQ(den::large_block_stats().mapped_blocks, before.mapped_blocks + 1);
}

TEST(Allocator, SmallTensorsAndComputationsAreUnchanged) {
  auto x = torch::rand({kLarge}, torch::TensorOptions().dtype(torch::kFloat64));
  auto small = torch::rand({1000}, torch::TensorOptions().dtype(torch::kFloat64));
  const auto expected = (x * 3 + 1).sum().item<double>();
  const auto expected_small = (small * 3 + 1).sum().item<double>();
  ASSERT_TRUE(den::tune_allocator());
  const auto before = den::large_block_stats();
  auto y = torch::empty_like(x).copy_(x);
  auto s = torch::empty_like(small).copy_(small);
  EXPECT_EQ((y * 3 + 1).sum().item<double>(), expected);  // bit for bit
  EXPECT_EQ((s * 3 + 1).sum().item<double>(), expected_small);
  EXPECT_GT(den::large_block_stats().mapped_blocks + den::large_block_stats().reused_blocks,
            before.mapped_blocks + before.reused_blocks);
  // 8 KB stays below large_block_bytes: not a large block.
  const auto mid = den::large_block_stats();
  auto tiny = torch::empty({1000}, torch::TensorOptions().dtype(torch::kFloat64));
  EXPECT_EQ(den::large_block_stats().mapped_blocks + den::large_block_stats().reused_blocks,
            mid.mapped_blocks + mid.reused_blocks);
}

TEST(Allocator, ReleaseUnmapsTheCacheAndAMemoryTrackerCountsThroughIt) {
  ASSERT_TRUE(den::tune_allocator());
  { auto t = torch::ones({kLarge}, torch::kFloat32); }
  ASSERT_GE(den::large_block_stats().cached_bytes, 4 * kLarge);
  EXPECT_GE(den::release_cached_blocks(), static_cast<size_t>(4 * kLarge));
  EXPECT_EQ(den::large_block_stats().cached_bytes, 0);
  {
    den::MemoryTracker tracker;
    const int64_t base = tracker.current_bytes();
    auto t = torch::full({kLarge}, 2.0f);
    EXPECT_GE(tracker.current_bytes() - base, 4 * kLarge);
    EXPECT_EQ(t.sum().item<float>(), 2.0f * kLarge);
  }
  // With the tracker gone, large tensors come from the cache again.
  const auto before = den::large_block_stats();
  auto after = torch::ones({kLarge}, torch::kFloat32);
  const auto now = den::large_block_stats();
  EXPECT_EQ(now.mapped_blocks + now.reused_blocks, before.mapped_blocks + before.reused_blocks + 1);
  EXPECT_EQ(after.sum().item<float>(), static_cast<float>(kLarge));
}
