#pragma once
// den fit and den eval as library calls: load a capture, hold out images, fit it with DEN (initialise, train
// with checkpoints) or a baseline (IO, DSC, ACLS: train/baselines/baseline.h), evaluate, and write the outputs.
// The pieces: what is asked (train/app/run_options.h), the methods (train/app/method.h), the capture prepared
// (train/app/prepared_capture.h), each method's fit (train/app/fit_method.h), the reports and output files
// (train/app/fit_outputs.h), and a saved fit loaded again (train/app/saved_model.h).
#include <den/train/app/method.h>
#include <den/train/app/prepared_capture.h>
#include <den/train/app/run_options.h>
#include <den/train/app/saved_model.h>
#include <den/train/fitted_svbrdf.h>
#include <den/train/init.h>
#include <den/train/refine_weights.h>
#include <den/train/trainer.h>

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace den {

/// The names of the methods run_fit knows (the registry's: train/app/method.h), as den fit's --method takes them.
const std::vector<std::string>& fit_methods();

/// Everything den fit writes to metrics.json, and "trace": [[seconds, training mse], ...] (DEN: each epoch's
/// running batch loss; a baseline: its loss after each half-step).
nlohmann::json run_fit(const RunOptions& options);

/// The same on a capture loaded already (by load_prepared_capture with the same capture options): the n_c
/// sweep fits one prepared capture many times.
nlohmann::json run_fit(const RunOptions& options, const PreparedCapture& capture);

}  // namespace den
