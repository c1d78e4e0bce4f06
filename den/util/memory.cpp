#include <den/util/memory.h>

#include <c10/core/Allocator.h>
#include <c10/core/CPUAllocator.h>
#include <c10/util/Exception.h>

#include <atomic>
#include <utility>

namespace den {
namespace {

/// The counting allocator and its counters. One per process and never destroyed: a storage allocated through it
/// keeps a pointer to it (StorageImpl::allocator_, used on resize) and a deleter that decrements its counters,
/// and either may be used long after the tracker that installed it is gone, even during static destruction.
class CountingAllocator final : public c10::Allocator {
 public:
  /// Carried by every DataPtr handed out: the wrapped allocator's own DataPtr, freed through its own deleter.
  struct Context {
    c10::DataPtr original;
    int64_t bytes;
  };

  c10::DataPtr allocate(size_t n) const override {
    c10::Allocator* base = base_.load(std::memory_order_acquire);
    // Zero bytes: nothing to count, and the wrapped allocator's empty DataPtr is returned as it is.
    if (n == 0) return base->allocate(0);
    c10::DataPtr original = base->allocate(n);
    void* data = original.get();
    const c10::Device device = original.device();
    auto* ctx = new Context{std::move(original), static_cast<int64_t>(n)};
    add(ctx->bytes);
    return c10::DataPtr(data, ctx, &delete_context, device);
  }

  // No raw interface: c10's raw_allocate needs context == data, and the context here is a separate object.
  // (LibTorch uses the raw interface of the CPU allocator only for oneDNN scratch memory.)
  c10::DeleterFnPtr raw_deleter() const override { return nullptr; }

  void set_base(c10::Allocator* base) { base_.store(base, std::memory_order_release); }

  void add(int64_t n) const {
    const int64_t now = current_.fetch_add(n, std::memory_order_relaxed) + n;
    int64_t seen = peak_.load(std::memory_order_relaxed);
    while (now > seen && !peak_.compare_exchange_weak(seen, now, std::memory_order_relaxed)) {
    }
  }
  void sub(int64_t n) const { current_.fetch_sub(n, std::memory_order_relaxed); }
  void reset_peak() { peak_.store(current_.load(std::memory_order_relaxed), std::memory_order_relaxed); }
  int64_t current() const { return current_.load(std::memory_order_relaxed); }
  int64_t peak() const { return peak_.load(std::memory_order_relaxed); }

  std::atomic<bool> installed{false};

 private:
  static void delete_context(void* p);

  std::atomic<c10::Allocator*> base_{nullptr};
  mutable std::atomic<int64_t> current_{0};
  mutable std::atomic<int64_t> peak_{0};
};

CountingAllocator& counting_allocator() {
  // Leaked on purpose (see the class comment).
  static auto* instance = new CountingAllocator();
  return *instance;
}

void CountingAllocator::delete_context(void* p) {
  auto* ctx = static_cast<Context*>(p);
  counting_allocator().sub(ctx->bytes);
  delete ctx;  // destroys `original`, which frees the memory through the wrapped allocator's deleter
}

// The allocator that was current when the tracker was installed, restored on removal. Only touched by the
// constructor and destructor, which the single-tracker rule serialises.
c10::Allocator* g_previous = nullptr;

}  // namespace

MemoryTracker::MemoryTracker() {
  CountingAllocator& counter = counting_allocator();
  bool expected = false;
  TORCH_CHECK(counter.installed.compare_exchange_strong(expected, true),
              "MemoryTracker: a tracker is already installed; nested or concurrent trackers are not supported "
              "(use the outer tracker's reset_peak() instead)");
  c10::Allocator* previous = c10::GetCPUAllocator();
  // The counter never wraps itself: an allocator left installed by someone's failed restore is not re-wrapped.
  TORCH_CHECK(previous != &counter, "MemoryTracker: the counting allocator is already the CPU allocator");
  g_previous = previous;
  counter.set_base(previous);
  counter.reset_peak();
  c10::SetCPUAllocator(&counter, kPriority);
  if (c10::GetCPUAllocator() != &counter) {
    counter.installed.store(false);
    TORCH_CHECK(false, "MemoryTracker: c10::SetCPUAllocator did not install the counting allocator");
  }
}

MemoryTracker::~MemoryTracker() {
  CountingAllocator& counter = counting_allocator();
  // Equal priority is needed to overwrite (c10 keeps the highest priority set). If someone replaced the counter
  // meanwhile, leave their allocator in place rather than clobber it.
  if (c10::GetCPUAllocator() == &counter) {
    c10::SetCPUAllocator(g_previous, kPriority);
  } else {
    TORCH_WARN("MemoryTracker: the CPU allocator was replaced while the tracker was installed; not restoring");
  }
  counter.installed.store(false);
}

void MemoryTracker::reset_peak() { counting_allocator().reset_peak(); }
int64_t MemoryTracker::peak_bytes() const { return counting_allocator().peak(); }
int64_t MemoryTracker::current_bytes() const { return counting_allocator().current(); }
bool MemoryTracker::active() { return counting_allocator().installed.load(); }

}  // namespace den
