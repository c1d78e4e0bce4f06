#pragma once
// A saved fit loaded again with the capture it was fitted to: a den fit --out folder (model.json with
// checkpoint.pt or fit.pt) or a .glb written by den export. What den eval, den relight and den export read.
#include <den/train/app/prepared_capture.h>
#include <den/train/fitted_svbrdf.h>

#include <nlohmann/json.hpp>

#include <memory>
#include <string>

namespace den {

/// A saved model (an output folder of run_fit) with the capture it was fitted to, loaded again and split as
/// for the fit.
struct SavedModel {
  std::string dir;
  nlohmann::json model;  ///< model.json
  RunOptions options;    ///< the options the fit was made under, from model.json (saved_run_options)
  std::string data;      ///< the capture's path (a DiLiGenT folder or a scene.json), as loaded
  PreparedCapture capture;
  std::unique_ptr<FittedSvbrdf> fit;
};

/// The options a fit was made under, from its model.json `m` (train/app/fit_outputs.h: model_json): RunOptions'
/// fields present over its defaults, the BrdfOptions' (colocated left to the capture, which knows its rig) and
/// the seed. n_s, n_t, shadowing, fresnel, drop_first, seed, test_stride, channels and n_c must be there; a
/// model.json without test_split is of a fit that held out every stride-th image ("stride"). Throws
/// nlohmann::json's exceptions for a missing or mistyped field, c10::Error for a value refused.
RunOptions saved_run_options(const nlohmann::json& m);

/// Load `model_dir` and its capture (`data`, "" = the data it was fitted to, from model.json): a den fit --out
/// folder, or a .glb written by den export (train/app/export.h), whose DEN_svbrdf data hold the fit exactly.
/// Throws c10::Error naming the file: model.json missing or malformed, a missing checkpoint.pt (DEN) or fit.pt
/// (baselines), an export without den's data, a capture whose channels or points differ from the fit's.
SavedModel load_saved_model(const std::string& model_dir, const std::string& data = "");

/// Recompute the metrics of a saved model (an output folder of run_fit) on `data` ("" = the data it was fitted
/// to, from its model.json).
nlohmann::json run_eval(const std::string& model_dir, const std::string& data);

}  // namespace den
