// The CPU memory tracker: counts tensor storage, restores the allocator, and frees correctly across its lifetime.
#include <den/util/memory.h>

#include <c10/core/CPUAllocator.h>
#include <gtest/gtest.h>
#include <torch/torch.h>

namespace {
constexpr int64_t kN = 1 << 20;  // 4 MiB of float32: far above any incidental allocation
}

TEST(MemoryTracker, AllocationRaisesCurrentAndPeak) {
  den::MemoryTracker tracker;
  const int64_t before = tracker.current_bytes();
  tracker.reset_peak();
  auto t = torch::empty({kN}, torch::kFloat32);
  EXPECT_GE(tracker.current_bytes() - before, 4 * kN);
  EXPECT_GE(tracker.peak_bytes() - before, 4 * kN);
}

TEST(MemoryTracker, FreeLowersCurrentNotPeak) {
  den::MemoryTracker tracker;
  const int64_t before = tracker.current_bytes();
  tracker.reset_peak();
  {
    auto t = torch::ones({kN}, torch::kFloat32);
    EXPECT_GE(tracker.current_bytes() - before, 4 * kN);
  }
  EXPECT_LT(tracker.current_bytes() - before, 4 * kN);
  EXPECT_GE(tracker.peak_bytes() - before, 4 * kN);
}

TEST(MemoryTracker, ResetPeak) {
  den::MemoryTracker tracker;
  { auto t = torch::zeros({kN}, torch::kFloat32); }
  EXPECT_GE(tracker.peak_bytes() - tracker.current_bytes(), 4 * kN);
  tracker.reset_peak();
  EXPECT_EQ(tracker.peak_bytes(), tracker.current_bytes());
  // A smaller tensor after the reset: the peak follows it, not the earlier larger one.
  const int64_t base = tracker.current_bytes();
  { auto t = torch::zeros({kN / 4}, torch::kFloat32); }
  EXPECT_GE(tracker.peak_bytes() - base, kN);
  EXPECT_LT(tracker.peak_bytes() - base, 4 * kN);
}

TEST(MemoryTracker, RestoresAllocator) {
  c10::Allocator* before = c10::GetCPUAllocator();
  {
    den::MemoryTracker tracker;
    EXPECT_NE(c10::GetCPUAllocator(), before);
    EXPECT_TRUE(den::MemoryTracker::active());
  }
  EXPECT_EQ(c10::GetCPUAllocator(), before);
  EXPECT_FALSE(den::MemoryTracker::active());
}

TEST(MemoryTracker, FreedAfterTrackerGone) {
  torch::Tensor survivor;
  int64_t with_survivor = 0;
  {
    den::MemoryTracker tracker;
    survivor = torch::full({kN}, 2.0f);
    with_survivor = tracker.current_bytes();
  }
  // Still readable and writable through its original memory, then freed by the counting deleter with no
  // tracker installed.
  survivor.add_(1.0f);
  EXPECT_FLOAT_EQ(survivor[kN - 1].item<float>(), 3.0f);
  survivor.reset();
  den::MemoryTracker later;
  EXPECT_LE(later.current_bytes(), with_survivor - 4 * kN);
}

TEST(MemoryTracker, AllocatedBeforeFreedInside) {
  auto before = torch::full({kN}, 1.0f);  // from the default allocator: its own deleter frees it
  den::MemoryTracker tracker;
  const int64_t current = tracker.current_bytes();
  before.reset();
  EXPECT_EQ(tracker.current_bytes(), current);
}

TEST(MemoryTracker, ResizeAfterTrackerGone) {
  // A storage made through the counter keeps a pointer to it and resizes through it later.
  torch::Tensor t;
  {
    den::MemoryTracker tracker;
    t = torch::empty({16}, torch::kFloat32);
  }
  t.resize_({kN});
  t.fill_(1.0f);
  EXPECT_FLOAT_EQ(t.sum().item<float>(), static_cast<float>(kN));
}

TEST(MemoryTracker, NestedRefused) {
  den::MemoryTracker outer;
  EXPECT_THROW({ den::MemoryTracker inner; }, c10::Error);
  // The refused attempt left the outer tracker working.
  EXPECT_TRUE(den::MemoryTracker::active());
  const int64_t before = outer.current_bytes();
  auto t = torch::empty({kN}, torch::kFloat32);
  EXPECT_GE(outer.current_bytes() - before, 4 * kN);
}

TEST(MemoryTracker, CountsParallelKernelsAndAutograd) {
  den::MemoryTracker tracker;
  auto x = torch::rand({256, 1024}, torch::kFloat64).requires_grad_(true);
  tracker.reset_peak();
  const int64_t base = tracker.current_bytes();
  auto y = (x.exp() * x.sin()).sum();
  auto g = torch::autograd::grad({y}, {x})[0];
  // At least the gradient is live at the end, and at least two saved intermediates were at the peak.
  EXPECT_GE(tracker.current_bytes() - base, x.numel() * 8);
  EXPECT_GE(tracker.peak_bytes() - base, 2 * x.numel() * 8);
  EXPECT_TRUE(torch::allclose(g, x.exp() * (x.sin() + x.cos())));
}
