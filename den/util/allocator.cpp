#include <den/util/allocator.h>

#include <c10/core/Allocator.h>
#include <c10/core/CPUAllocator.h>
#include <c10/util/Exception.h>

#include <map>
#include <mutex>
#include <unordered_map>

#if defined(__GLIBC__)
#include <malloc.h>
#endif
#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace den {
namespace {

#if defined(__linux__)
constexpr size_t kHugePage = size_t(2) << 20;  // x86-64's transparent huge page

/// c10 CPU allocator: large blocks from 2 MB-aligned mappings, kept after they are freed for the next request of
/// about their size; small ones from the allocator it replaced. One per process, never destroyed: storages
/// allocated through it keep its deleter, which may run during static destruction.
class LargeBlockCache final : public c10::Allocator {
 public:
  LargeBlockCache(c10::Allocator* small, const AllocatorOptions& options) : small_(small), options_(options) {}

  c10::DataPtr allocate(size_t n) const override {
    if (n < options_.large_block_bytes) return small_->allocate(n);
    void* p = take(n);
    return {p, p, &release, c10::Device(c10::DeviceType::CPU)};
  }
  c10::DeleterFnPtr raw_deleter() const override { return &release; }

  LargeBlockStats stats() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return stats_;
  }
  size_t release_cached() const {
    std::lock_guard<std::mutex> lock(mutex_);
    size_t freed = 0;
    for (const auto& [size, p] : free_) {
      munmap(p, size);
      freed += size;
    }
    free_.clear();
    stats_.cached_bytes = 0;
    return freed;
  }

 private:
  static void release(void* p);

  /// A block of at least n bytes: the smallest cached one within a quarter above n's rounded size, else new.
  void* take(size_t n) const {
    const size_t size = (n + kHugePage - 1) / kHugePage * kHugePage;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      auto it = free_.lower_bound(size);
      if (it != free_.end() && it->first <= size + size / 4) {
        void* p = it->second;
        live_[p] = it->first;
        stats_.cached_bytes -= static_cast<int64_t>(it->first);
        stats_.live_bytes += static_cast<int64_t>(it->first);
        ++stats_.reused_blocks;
        free_.erase(it);
        return p;
      }
    }
    void* p = map(size);
    std::lock_guard<std::mutex> lock(mutex_);
    live_[p] = size;
    stats_.live_bytes += static_cast<int64_t>(size);
    stats_.mapped_bytes += static_cast<int64_t>(size);
    ++stats_.mapped_blocks;
    return p;
  }

  /// `size` bytes (a multiple of 2 MB), 2 MB-aligned so that the whole range can be backed by huge pages.
  void* map(size_t size) const {
    void* raw = mmap(nullptr, size + kHugePage, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    TORCH_CHECK(raw != MAP_FAILED, "den: out of memory: cannot map ", size, " bytes for a tensor");
    const auto start = reinterpret_cast<uintptr_t>(raw);
    const auto aligned = (start + kHugePage - 1) / kHugePage * kHugePage;
    if (aligned > start) munmap(raw, aligned - start);
    const uintptr_t tail = start + size + kHugePage - (aligned + size);
    if (tail > 0) munmap(reinterpret_cast<void*>(aligned + size), tail);
    if (options_.huge_pages) madvise(reinterpret_cast<void*>(aligned), size, MADV_HUGEPAGE);  // a hint only
    return reinterpret_cast<void*>(aligned);
  }

  void give_back(void* p) const {
    size_t size = 0;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      auto it = live_.find(p);
      TORCH_INTERNAL_ASSERT(it != live_.end(), "den: a large block freed twice or never allocated");
      size = it->second;
      live_.erase(it);
      stats_.live_bytes -= static_cast<int64_t>(size);
      if (static_cast<size_t>(stats_.cached_bytes) + size <= options_.cache_bytes) {
        free_.emplace(size, p);
        stats_.cached_bytes += static_cast<int64_t>(size);
        return;
      }
    }
    munmap(p, size);
  }

  c10::Allocator* small_;
  AllocatorOptions options_;
  mutable std::mutex mutex_;
  mutable std::multimap<size_t, void*> free_;      // size -> block, free
  mutable std::unordered_map<void*, size_t> live_;  // block -> size, in use
  mutable LargeBlockStats stats_;
};

LargeBlockCache* g_cache = nullptr;

void LargeBlockCache::release(void* p) { g_cache->give_back(p); }
#endif

bool tune_glibc() {
#if defined(__GLIBC__)
  constexpr int kMmapThreshold = 32 * 1024 * 1024;  // glibc's largest allowed value on 64-bit
  constexpr int kTrimThreshold = 1024 * 1024 * 1024;  // keep up to 1 GB of freed heap mapped for reuse
  constexpr int kTopPad = 64 * 1024 * 1024;            // grow the heap in 64 MB steps
  return mallopt(M_MMAP_THRESHOLD, kMmapThreshold) == 1 && mallopt(M_TRIM_THRESHOLD, kTrimThreshold) == 1 &&
         mallopt(M_TOP_PAD, kTopPad) == 1;
#else
  return false;
#endif
}
}  // namespace

bool tune_allocator(const AllocatorOptions& options) {
  static const bool done = [&] {
    const bool glibc = tune_glibc();
#if defined(__linux__)
    g_cache = new LargeBlockCache(c10::GetCPUAllocator(), options);
    c10::SetCPUAllocator(g_cache, /*priority=*/1);  // above c10's default (0), below den::MemoryTracker
    return glibc && c10::GetCPUAllocator() == g_cache;
#else
    (void)options;
    return false;
#endif
  }();
  return done;
}

LargeBlockStats large_block_stats() {
#if defined(__linux__)
  if (g_cache) return g_cache->stats();
#endif
  return {};
}

size_t release_cached_blocks() {
#if defined(__linux__)
  if (g_cache) return g_cache->release_cached();
#endif
  return 0;
}

}  // namespace den
