#pragma once
// A capture's observations split into training and held-out images, prepared once (DESIGN.md 2): every method
// fits the training split, and scoring, per-image metrics, outputs and den eval read the same prepared form.
#include <den/train/app/capture.h>

#include <vector>

namespace den {

struct CaptureSplit {
  std::vector<int64_t> train, test;   ///< the capture's image indices of each split
  PreparedObservations prep_train;    ///< [n_p, |train|, ...]
  PreparedObservations prep_test;     ///< [n_p, |test|, ...]; undefined tensors when nothing is held out

  /// Image j of the capture (in train or test), prepared: a selection from the split that holds it.
  PreparedObservations image(int64_t j) const;
  bool held_out(int64_t j) const;
};

/// Prepare the capture under its model options once and split it: every stride-th image held out
/// (held_out_images; 0: none).
CaptureSplit split_capture(const Capture& capture, int64_t stride);

}  // namespace den
