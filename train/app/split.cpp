#include <den/train/app/split.h>

#include <algorithm>

namespace den {

namespace {
/// Whether `j` is in `sorted` (ascending), in log time: captures may hold a million images.
bool listed(const std::vector<int64_t>& sorted, int64_t j) { return std::binary_search(sorted.begin(), sorted.end(), j); }

std::vector<int64_t> sorted(std::vector<int64_t> v) {
  std::sort(v.begin(), v.end());
  return v;
}

std::vector<int64_t> without(std::vector<int64_t> images, const std::vector<int64_t>& excluded) {
  const auto ex = sorted(excluded);
  images.erase(std::remove_if(images.begin(), images.end(), [&](int64_t j) { return listed(ex, j); }), images.end());
  return images;
}
}  // namespace

CaptureSplit split_capture(const Capture& c, int64_t stride, const std::string& split,
                           const std::vector<int64_t>& excluded) {
  CaptureSplit s;
  s.test = held_out_images(c.obs.m(), stride, split);
  s.train = other_images(c.obs.m(), s.test);
  TORCH_CHECK(!s.train.empty(), c.source, ": no training images left after holding out one in ", stride, " of ",
              c.obs.m());
  // Each split's images selected, then prepared: the same values as preparing all and selecting (prepare works
  // per observation), without copying the prepared tensors, which are larger than the observations.
  s.prep_train = prepare(select_images(c.obs, s.train), c.brdf, c.source);
  if (!s.test.empty()) s.prep_test = prepare(select_images(c.obs, s.test), c.brdf, c.source);
  return excluded.empty() ? s : exclude_images(s, excluded, c.source);
}

CaptureSplit exclude_images(const CaptureSplit& s, const std::vector<int64_t>& excluded, const std::string& source) {
  // Positions, within each split, of the images that stay.
  const auto ex = sorted(excluded);
  auto kept = [&](const std::vector<int64_t>& images) {
    std::vector<int64_t> k;
    for (size_t i = 0; i < images.size(); ++i)
      if (!listed(ex, images[i])) k.push_back(static_cast<int64_t>(i));
    return k;
  };
  CaptureSplit r;
  r.train = without(s.train, excluded);
  r.test = without(s.test, excluded);
  TORCH_CHECK(!r.train.empty(), source, ": no training images left after leaving out ", excluded.size(),
              " faulty ones");
  r.prep_train = s.prep_train.select_images(kept(s.train));
  if (!r.test.empty()) r.prep_test = s.prep_test.select_images(kept(s.test));
  return r;
}

bool CaptureSplit::held_out(int64_t j) const { return listed(test, j); }

PreparedObservations CaptureSplit::image(int64_t j) const {
  const auto& images = held_out(j) ? test : train;
  auto it = std::lower_bound(images.begin(), images.end(), j);
  TORCH_CHECK(it != images.end() && *it == j, "CaptureSplit::image: image ", j, " is in neither split");
  const int64_t k = it - images.begin();
  return (held_out(j) ? prep_test : prep_train).select_images({k});
}

}  // namespace den
