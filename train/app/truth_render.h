#pragma once
// What the true materials of a den synth capture render on its gathered observations: the ceiling any fitted
// SVBRDF can reach there. A fit's PSNR below this ceiling is the model's and the optimiser's doing; the ceiling's
// own distance from the noise floor is the gather's (bilinear sampling of pixels that average a footprint,
// silhouettes, texels that stand for two surface points) and the sensor's.
#include <den/train/app/split.h>

#include <nlohmann/json.hpp>

namespace den {

/// I_true = sum_k w_k f_k(i, o) V L (i.n) M for the observations `obs` of `capture`'s points, with w the true
/// weights (capture.material_weights [n_p, K]) and f_k the materials (capture.material_specs, evaluated as
/// den synth renders them). The directions are rebuilt from the cosines in the local frame (n = +z, i in the
/// xz-plane; the materials are isotropic): i.o = 2 (i.h)^2 - 1, cos phi = (i.o - (i.n)(o.n)) / (sin_i sin_o);
/// co-located: o = i. Returns [n_p, m, 3] in obs's dtype, 0 where obs is masked. Throws c10::Error when the
/// capture has no material ground truth or obs is not RGB.
torch::Tensor render_ground_truth(const Capture& capture, const PreparedObservations& obs);

/// {"psnr_db", "psnr_test_db"} of render_ground_truth on the split's training and held-out observations, or
/// null when the capture has no material ground truth.
nlohmann::json ground_truth_render_metrics(const Capture& capture, const CaptureSplit& split);

}  // namespace den
