#include <den/util/gather_rows.h>

#include <ATen/Parallel.h>

#include <algorithm>
#include <cstring>

namespace den {
namespace {
/// The common row count of the defined sources (-1 if none is defined); refuses a 0-d source or a mismatch.
int64_t common_rows(const std::vector<torch::Tensor>& sources) {
  int64_t n = -1;
  for (size_t t = 0; t < sources.size(); ++t) {
    const auto& s = sources[t];
    if (!s.defined()) continue;
    TORCH_CHECK(s.dim() >= 1, "gather_rows: source ", t, " is 0-d; expected [n, ...]");
    TORCH_CHECK(n < 0 || s.size(0) == n, "gather_rows: source ", t, " has ", s.size(0), " rows, source 0 of the ",
                "defined ones has ", n, "; expected every source with the same n");
    n = s.size(0);
  }
  return n;
}

/// `rows` as contiguous int64 [k], each checked to lie in [0, n).
torch::Tensor checked_rows(const torch::Tensor& rows, int64_t n) {
  TORCH_CHECK(rows.defined() && rows.dim() == 1, "gather_rows: rows must be a 1-d index tensor [k], got ",
              rows.defined() ? rows.sizes() : c10::IntArrayRef{});
  TORCH_CHECK(rows.scalar_type() == torch::kInt64 || rows.scalar_type() == torch::kInt32,
              "gather_rows: rows must be int64 or int32, got ", rows.scalar_type());
  auto r = rows.to(torch::kInt64).contiguous();
  if (r.numel() > 0 && n >= 0) {  // one pass over the indices (a batch's 1024), not two reductions
    const int64_t* p = r.data_ptr<int64_t>();
    const auto [lo, hi] = std::minmax_element(p, p + r.numel());
    TORCH_CHECK(*lo >= 0 && *hi < n, "gather_rows: rows holds indices in [", *lo, ", ", *hi, "]; expected [0, ", n,
                ")");
  }
  return r;
}

/// Rows ahead whose source lines are requested before they are copied: the rows are random, so the hardware
/// prefetcher cannot see the next one coming, and each row's first lines would otherwise wait for memory.
/// Two rows ahead hide that latency; a deeper lookahead is slower (den bench epoch measures it).
constexpr int64_t kPrefetchRows = 2;

/// One row of every copy: what a source row of index `row` spans, cache line by cache line.
template <typename Copies>
inline void prefetch_rows(const Copies& copies, int64_t row) {
  for (const auto& c : copies) {
    const char* p = c.src + row * c.row_bytes;
    for (size_t b = 0; b < c.row_bytes; b += 64) __builtin_prefetch(p + b);
  }
}
}  // namespace

std::vector<torch::Tensor> gather_rows(const std::vector<torch::Tensor>& sources, const torch::Tensor& rows) {
  const int64_t n = common_rows(sources);
  const auto r = checked_rows(rows, n);
  const int64_t k = r.numel();
  std::vector<torch::Tensor> out(sources.size());
  struct Copy {
    const char* src;
    char* dst;
    size_t row_bytes;
  };
  std::vector<Copy> copies;
  for (size_t t = 0; t < sources.size(); ++t) {
    const auto& s = sources[t];
    if (!s.defined()) continue;
    if (!s.is_contiguous()) {
      out[t] = s.index_select(0, r);
      continue;
    }
    auto sizes = s.sizes().vec();
    sizes[0] = k;
    out[t] = torch::empty(sizes, s.options());
    const size_t row_bytes = static_cast<size_t>(s.numel() / std::max<int64_t>(1, n)) * s.element_size();
    copies.push_back({static_cast<const char*>(s.data_ptr()), static_cast<char*>(out[t].data_ptr()), row_bytes});
  }
  if (copies.empty() || k == 0) return out;
  const int64_t* idx = r.data_ptr<int64_t>();
  at::parallel_for(0, k, 16, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      if (i + kPrefetchRows < end) prefetch_rows(copies, idx[i + kPrefetchRows]);
      for (const auto& c : copies) std::memcpy(c.dst + i * c.row_bytes, c.src + idx[i] * c.row_bytes, c.row_bytes);
    }
  });
  return out;
}

}  // namespace den
