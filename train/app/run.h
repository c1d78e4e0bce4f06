#pragma once
// den fit and den eval as library calls: load a capture, hold out images, fit it with DEN (initialise, train
// with checkpoints) or a baseline (IO, DSC, ACLS: train/baselines/baseline.h), evaluate, and write the outputs.
#include <den/scene/shadow_horizons.h>
#include <den/train/app/split.h>
#include <den/train/fitted_svbrdf.h>
#include <den/train/init.h>
#include <den/train/refine_weights.h>
#include <den/train/trainer.h>

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace den {

/// RunOptions::io_start: the validated start (`den fit --io-start auto`), and its cap on IO's alternations.
constexpr int64_t kIoStartAuto = -1;
constexpr int64_t kIoStartAutoAlternations = 100;
/// auto runs IO only with a budget of at least this many seconds. Measured (README, "The IO start, validated"):
/// with 5 s, IO's half left DEN too little for the weights' refinement (held out -1.37 dB on pot1, -0.25 on
/// cat); with 10 s it gained (+0.27, +0.16).
constexpr double kIoStartAutoMinSeconds = 10.0;

struct RunOptions {
  RunOptions() = default;
  /// DiLiGenT folder, a scene.json of a mesh capture, or "" = built-in synthetic capture.
  TORCH_ARG(std::string, data) = "";
  TORCH_ARG(std::string, out) = "";      ///< output folder ("" = write nothing)
  /// "den" (k-means start), "rden" (random start), or a baseline: "io", "dsc", "acls".
  TORCH_ARG(std::string, method) = "den";
  /// Number of bases; 0: ACLS 3, else the capture's known number (the synthetic sphere's 3, a den synth
  /// capture's materials), else 9.
  TORCH_ARG(int64_t, n_c) = 0;
  TORCH_ARG(InitMethod, init) = InitMethod::KMeans;
  TORCH_ARG(int64_t, test_stride) = 8;   ///< one in every test_stride images held out (0: none)
  /// How the held-out images spread: "rotated" (one per row of a light grid, its column rotating) or "stride"
  /// (every test_stride-th image; den's split before 2026-12-16). See held_out_images.
  TORCH_ARG(std::string, test_split) = "rotated";
  /// Faulty images (train/app/faulty_images.h) are found after a first short fit and left out of training and
  /// scoring (false), or kept (true); metrics.json lists them either way.
  TORCH_ARG(bool, keep_faulty_images) = false;
  /// Choose the model's terms for this capture (train/app/term_select.h: visibility, S, F, n_s, n_c) by their
  /// score on a validation split of the training images, instead of taking brdf(), visibility() and n_c() as
  /// given.
  TORCH_ARG(bool, auto_terms) = false;
  TORCH_ARG(int64_t, drop_first) = 0;
  TORCH_ARG(BrdfOptions, brdf) = BrdfOptions();
  /// DEN's training (its defaults are den fit's); for a baseline, epochs() caps its iterations. seconds() is the
  /// budget of the whole fit for every method: the k-means start, the training and DEN's final encoding (DEN's
  /// trainer gets what the start and one full pass leave of it); metrics.json's "seconds" is that wall time.
  TORCH_ARG(TrainerOptions, trainer) = TrainerOptions();
  /// DEN's exact forward (autograd through S) instead of the Eq. 11 backward: slower, the trade table's row.
  TORCH_ARG(bool, exact_shadowing) = false;
  /// Floating dtype of the observations and the model (float32 or float64).
  TORCH_ARG(torch::ScalarType, dtype) = torch::kFloat32;
  /// Perturb the normals' polar angles by uniform noise of this amplitude in degrees before fitting
  /// (perturb_normals; 0: the capture's own normals). Seeded by the trainer's seed.
  TORCH_ARG(double, normal_noise_deg) = 0.0;
  /// A co-located capture fitted with the general model (expand_colocated): the trade table's baseline row.
  TORCH_ARG(bool, general_model) = false;
  /// scene.json captures: the texture atlas is texture_size x texture_size texels.
  TORCH_ARG(int64_t, texture_size) = CaptureOptions().texture_size();
  /// scene.json captures: Embree visibility (camera and light); off only to measure what it is worth.
  TORCH_ARG(bool, visibility) = true;
  /// Normal-map captures: horizon maps fitted to the training photographs' shadows where the height field misses
  /// them, adopted only if they predict a validation split's shadows (train/app/shadow_refine.h).
  TORCH_ARG(bool, shadow_horizons) = true;
  /// DEN: after training, each point's blend weights solved exactly under the bases DEN learnt, a ridge towards
  /// the encoder's weights whose strength a validation split of the training images chooses; adopted only where
  /// it lowers that split's error (train/refine_weights.h; metrics.json "refine_weights").
  TORCH_ARG(bool, refine_weights) = true;
  /// DEN: start from IO's tables (train/app/io_start.h; metrics.json "io_start"), IO within half of what the
  /// k-means start leaves of the budget. kIoStartAuto: validated, IO fitting all but every 4th training image,
  /// which score the tables after each alternation; the best-scoring start DEN, only if they score better than
  /// the k-means tables (IO stops after two alternations without a better score, or at kIoStartAutoAlternations).
  /// It applies to den from the k-means start in one process with a budget of at least kIoStartAutoMinSeconds
  /// (trainer().seconds(), which sizes IO); elsewhere DEN keeps its own start. N > 0: N alternations on every training image, unvalidated
  /// (refused where it does not apply). 0: none. auto is the default (measured on DiLiGenT: README, "The IO
  /// start, validated").
  TORCH_ARG(int64_t, io_start) = kIoStartAuto;
  /// images/ holds every image's photo, rendering and error map (default: three, see write_images).
  TORCH_ARG(bool, all_images) = false;
  TORCH_ARG(bool, resume) = false;
  TORCH_ARG(bool, progress) = true;
  /// A data-parallel fit (train/distributed/communicator.h; den fit joins one under torchrun): every rank loads
  /// and prepares the capture, trains DEN on its shard of the points, and rank 0 alone claims the output folder,
  /// writes the checkpoints and outputs and computes the metrics over all points. Default: one process.
  TORCH_ARG(Communicator, communicator) = Communicator();
};

/// The methods run_fit knows.
const std::vector<std::string>& fit_methods();

/// A capture loaded as `options` say (data, drop_first, brdf, dtype, normal noise, general model, seed) and split
/// into prepared training and held-out images (test_stride): what run_fit fits, prepared once.
struct PreparedCapture {
  Capture capture;
  CaptureSplit split;
  /// What was decided while preparing, for metrics.json: "faulty_images" (train/app/faulty_images.h) and,
  /// with auto_terms, "terms" (train/app/term_select.h).
  nlohmann::json report = nlohmann::json::object();
  /// The options the capture was prepared under (auto_terms resolved: brdf, visibility and n_c as chosen).
  RunOptions options;
  /// The horizons in capture.obs.V (train/app/shadow_refine.h); an undefined elevation: none adopted.
  ShadowHorizons shadow_horizons;
};
PreparedCapture load_prepared_capture(const RunOptions& options);

/// The same on a capture loaded already (as load_capture returns it for `options`): adjusted (dtype, noise,
/// general model), its terms chosen (auto_terms), split, and screened for faulty images.
PreparedCapture prepare_capture(Capture capture, const RunOptions& options);

/// Everything den fit writes to metrics.json, and "trace": [[seconds, training mse], ...] (DEN: each epoch's
/// running batch loss; a baseline: its loss after each half-step).
nlohmann::json run_fit(const RunOptions& options);

/// The same on a capture loaded already (by load_prepared_capture with the same capture options): the n_c
/// sweep fits one prepared capture many times.
nlohmann::json run_fit(const RunOptions& options, const PreparedCapture& capture);

/// A saved model (an output folder of run_fit) with the capture it was fitted to, loaded again and split as
/// for the fit: what den eval, den relight and den export read.
struct SavedModel {
  std::string dir;
  nlohmann::json model;  ///< model.json
  std::string data;      ///< the capture's path (a DiLiGenT folder or a scene.json), as loaded
  PreparedCapture capture;
  std::unique_ptr<FittedSvbrdf> fit;
};

/// Load `model_dir` and its capture (`data`, "" = the data it was fitted to, from model.json): a den fit --out
/// folder, or a .glb written by den export (train/app/export.h), whose DEN_svbrdf data hold the fit exactly.
/// Throws c10::Error naming the file: model.json missing or malformed, a missing checkpoint.pt (DEN) or fit.pt
/// (baselines), an export without den's data, a capture whose channels or points differ from the fit's.
SavedModel load_saved_model(const std::string& model_dir, const std::string& data = "");

/// Recompute the metrics of a saved model (an output folder of run_fit) on `data` ("" = the data it was fitted
/// to, from its model.json).
nlohmann::json run_eval(const std::string& model_dir, const std::string& data);

}  // namespace den
