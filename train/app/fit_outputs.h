#pragma once
// What run_fit reports and writes beside the fit's metrics (train/app/metrics.h): the description of the capture
// and model every report carries, the options and machine metrics.json records, model.json (what den eval,
// den relight and den export load a fit by: train/app/saved_model.h), and the output folder's files.
#include <den/train/app/prepared_capture.h>
#include <den/train/fitted_svbrdf.h>

#include <nlohmann/json.hpp>

#include <filesystem>

namespace den {

/// What every report says about the capture and the model, beside the metrics: data, source, method, n_c,
/// n_points, n_images, n_test_images, n_train_images.
void describe(nlohmann::json& j, const Capture& c, const CaptureSplit& s, const std::string& method, int64_t n_c);

/// metrics.json's record of how the fit ran: the options (seed, dtype, the capture's n_s, shadowing and fresnel,
/// exact_shadowing, normal_noise_deg, visibility as applied, test_split), threads, world_size, openmp_wait,
/// blas_core and kernel_isa.
void describe_run(nlohmann::json& j, const RunOptions& o, const PreparedCapture& pc);

/// model.json: the options the fit was made under (data, method, n_c, test_stride, drop_first, seed, dtype,
/// exact_shadowing, normal_noise_deg, general_model, texture_size, visibility, test_split), the capture's
/// BrdfOptions, channels and f0, the images left out (excluded_images) and whether the fit has shadow horizons
/// (shadow_horizons). write_outputs adds refined_weights.
nlohmann::json model_json(const RunOptions& o, const PreparedCapture& pc);

/// Every output file into `out`: model.json, fit.pt (a baseline, or DEN's refined weights), basis.json and
/// basis.csv, weights.exr and images/, trace.csv, capture.json, shadow_horizons.pt, and metrics.json last.
void write_outputs(const std::filesystem::path& out, const RunOptions& o, const PreparedCapture& pc,
                   const FittedSvbrdf& fit, const nlohmann::json& metrics);

}  // namespace den
