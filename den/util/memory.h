#pragma once
// Peak-memory measurement on the CPU for benchmarks. LibTorch's CPU backend keeps no memory statistics (there is
// no CPU counterpart of torch.cuda.max_memory_allocated), so the tracker wraps the CPU allocator and counts.
//
// What is counted: the bytes of tensor storage requested from c10's CPU allocator (at::empty and everything
// built on it: operator outputs, autograd's saved tensors and gradients). Not counted: allocator padding and
// alignment, tensor and autograd-graph metadata, std::vector buffers inside kernels, thread stacks, oneDNN or
// OpenMP scratch memory that bypasses c10. It is a measure of tensor traffic, not of the process's RSS.
#include <cstddef>
#include <cstdint>

namespace den {

/// While an instance is alive, every CPU tensor allocation goes through a counting allocator.
///
/// Construction installs the counter with c10::SetCPUAllocator at priority kPriority, forwarding to the allocator
/// that was current; destruction restores that allocator. The counting state is process-wide (a singleton that
/// outlives every tracker), so storage allocated while a tracker was installed may be freed at any later time,
/// and storage allocated before installation is freed by its own deleter, untouched.
///
/// One tracker at a time: constructing a second while one is alive throws (c10::Error). Install and remove it
/// while no other thread is allocating tensors (c10::SetAllocator is not thread-safe); counting itself is
/// thread-safe (atomics), so intra-op parallel kernels are measured correctly.
///
/// Side effect: c10 keeps the highest priority ever set for a device, so after a tracker has been used, a later
/// c10::SetCPUAllocator call with a priority below kPriority is ignored by c10.
class MemoryTracker {
 public:
  static constexpr uint8_t kPriority = 255;

  MemoryTracker();
  ~MemoryTracker();
  MemoryTracker(const MemoryTracker&) = delete;
  MemoryTracker& operator=(const MemoryTracker&) = delete;

  /// Start a new peak window: the peak becomes the current live byte count.
  void reset_peak();
  /// Highest live byte count since the last reset_peak or this tracker's construction (which resets it).
  int64_t peak_bytes() const;
  /// Bytes currently live that were allocated through the counter (by this or an earlier tracker).
  int64_t current_bytes() const;

  /// Whether a tracker is installed now.
  static bool active();
};

}  // namespace den
