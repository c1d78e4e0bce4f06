#pragma once
// The metrics den fit writes to metrics.json and den eval prints, the same for every method: training and
// held-out PSNR and RMSE (Eq. 10 through den::squared_error), per image, where the training error sits, and the
// comparison with a known answer when the capture has one.
#include <den/train/app/split.h>
#include <den/train/fitted_svbrdf.h>

#include <nlohmann/json.hpp>

namespace den {

nlohmann::json fit_metrics(const FittedSvbrdf& fit, const CaptureSplit& split, const Capture& capture);

/// Where the error of `rendered` against `obs` sits: observations far darker than rendered (I < I^ / 4 with I^
/// above 0.02) behave like cast shadows, which the model does not represent.
nlohmann::json error_breakdown(const torch::Tensor& rendered, const PreparedObservations& obs);

}  // namespace den
