#include <den/train/app/split.h>

#include <algorithm>

namespace den {

CaptureSplit split_capture(const Capture& c, int64_t stride) {
  CaptureSplit s;
  s.test = held_out_images(c.obs.m(), stride);
  s.train = other_images(c.obs.m(), s.test);
  TORCH_CHECK(!s.train.empty(), c.source, ": no training images left after holding out every ", stride,
              "th image of ", c.obs.m());
  const auto all = prepare(c.obs, c.brdf, c.source);
  s.prep_train = all.select_images(s.train);
  if (!s.test.empty()) s.prep_test = all.select_images(s.test);
  return s;
}

bool CaptureSplit::held_out(int64_t j) const { return std::find(test.begin(), test.end(), j) != test.end(); }

PreparedObservations CaptureSplit::image(int64_t j) const {
  const auto& images = held_out(j) ? test : train;
  auto it = std::find(images.begin(), images.end(), j);
  TORCH_CHECK(it != images.end(), "CaptureSplit::image: image ", j, " is in neither split");
  const int64_t k = it - images.begin();
  return (held_out(j) ? prep_test : prep_train).select_images({k});
}

}  // namespace den
