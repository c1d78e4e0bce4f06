#include <den/util/hash.h>

#include <cstdio>

namespace den {

std::string hash_tensors(const std::vector<torch::Tensor>& tensors) {
  uint64_t h = 1469598103934665603ull;
  auto mix = [&](const void* data, size_t n) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (size_t i = 0; i < n; ++i) {
      h ^= p[i];
      h *= 1099511628211ull;
    }
  };
  for (const auto& t : tensors) {
    if (!t.defined()) {
      mix("undef", 5);
      continue;
    }
    auto c = t.contiguous();
    for (int64_t s : c.sizes()) mix(&s, sizeof s);
    const auto type = static_cast<int>(c.scalar_type());
    mix(&type, sizeof type);
    mix(c.data_ptr(), c.numel() * c.element_size());
  }
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

}  // namespace den
