#pragma once
// A capture's observations split into training and held-out images, prepared once (docs/design.md 2): every method
// fits the training split, and scoring, per-image metrics, outputs and den eval read the same prepared form.
#include <den/train/app/capture.h>

#include <string>
#include <vector>

namespace den {

struct CaptureSplit {
  std::vector<int64_t> train, test;   ///< the capture's image indices of each split, ascending
  PreparedObservations prep_train;    ///< [n_p, |train|, ...]
  PreparedObservations prep_test;     ///< [n_p, |test|, ...]; undefined tensors when nothing is held out

  /// Image j of the capture (in train or test), prepared: a selection from the split that holds it.
  PreparedObservations image(int64_t j) const;
  /// Whether image j is in test (a binary search: test must be ascending, as split_capture makes it).
  bool held_out(int64_t j) const;
};

/// Prepare the capture under its model options once and split it: one image in every `stride` held out, spread
/// as `split` says (held_out_images; stride 0: none). Images in `excluded` (faulty images, train/app/
/// faulty_images.h) are in neither split.
CaptureSplit split_capture(const Capture& capture, int64_t stride, const std::string& split = "rotated",
                           const std::vector<int64_t>& excluded = {});

/// The split without the images in `excluded` (capture indices), without preparing again.
CaptureSplit exclude_images(const CaptureSplit& split, const std::vector<int64_t>& excluded,
                            const std::string& source);

}  // namespace den
