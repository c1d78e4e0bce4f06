#pragma once
// den's CPU memory settings for processes that make many large tensor temporaries.
//
// glibc serves blocks above its mmap threshold (128 KB, growing to at most 32 MB) with fresh mmap pages and
// returns freed heap top above 128 KB to the system, so every large temporary of a tensor expression is
// page-faulted and zeroed anew, at a cost in kernel time for every 4 KB page. den's observation tensors are
// 20-130 MB each ([n_p, m, K] of a DiLiGenT object), so preparing them can spend more time in page faults than
// in arithmetic.
//
// tune_allocator does two things:
// - glibc keeps blocks up to 32 MB on the heap, and the freed heap mapped (mallopt);
// - c10's CPU allocator becomes a LargeBlockCache: blocks of large_block_bytes or more are mapped 2 MB-aligned
//   with transparent huge pages requested (madvise), and freed ones are kept, up to cache_bytes, for the next
//   request of their size (best fit within a quarter above it). Smaller ones go to the allocator that was
//   current.
// Results are bit-identical (only where memory comes from changes). The timings are in docs/performance.md.
// The den program calls it first thing; a host program may call it too (it changes the whole process).
#include <cstddef>
#include <cstdint>

namespace den {

struct AllocatorOptions {
  /// Requests of at least this many bytes go to the large-block cache.
  size_t large_block_bytes = size_t(1) << 20;
  /// Freed large blocks kept for reuse, in bytes (0: none kept); beyond it they are unmapped.
  size_t cache_bytes = size_t(4) << 30;
  /// Ask for transparent huge pages on large blocks (madvise MADV_HUGEPAGE; honoured when the kernel's
  /// transparent_hugepage setting is "madvise" or "always").
  bool huge_pages = true;
};

/// Raise glibc's mmap and trim thresholds and install the large-block cache as c10's CPU allocator (once per
/// process; a second call changes nothing and returns the first's result). Returns false where either is not
/// available (not glibc, not Linux).
bool tune_allocator(const AllocatorOptions& options = AllocatorOptions());

/// What the large-block cache did so far (all zero before tune_allocator).
struct LargeBlockStats {
  int64_t mapped_blocks = 0;   ///< requests served by a fresh mapping
  int64_t reused_blocks = 0;   ///< requests served from the cache
  int64_t mapped_bytes = 0;    ///< bytes mapped over the process's life
  int64_t cached_bytes = 0;    ///< bytes held free in the cache now
  int64_t live_bytes = 0;      ///< bytes of large blocks in use now
};
LargeBlockStats large_block_stats();

/// Unmap every cached free block (e.g. before a host program's own memory-hungry phase). Returns the bytes freed.
size_t release_cached_blocks();

}  // namespace den
