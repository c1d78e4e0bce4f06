#pragma once
// What den fit is asked to do (RunOptions), and its JSON form: one home for the field names that model.json,
// metrics.json and the checkpoint fingerprint's extra keys read (train/app/fit_outputs.h, train/app/den_fit.h).
#include <den/train/app/capture.h>
#include <den/train/app/method.h>
#include <den/train/init.h>
#include <den/train/trainer.h>

#include <nlohmann/json.hpp>

#include <string>

namespace den {

/// RunOptions::io_start: the validated start (`den fit --io-start auto`), and its cap on IO's alternations.
constexpr int64_t kIoStartAuto = -1;
constexpr int64_t kIoStartAutoAlternations = 100;
/// auto runs IO only with a budget of at least this many seconds: with less, IO's half of it leaves DEN too
/// little for the weights' refinement (measured on DiLiGenT: docs/results.md).
constexpr double kIoStartAutoMinSeconds = 10.0;

struct RunOptions {
  RunOptions() = default;
  /// DiLiGenT folder, a scene.json of a mesh capture, or "" = built-in synthetic capture.
  TORCH_ARG(std::string, data) = "";
  TORCH_ARG(std::string, out) = "";      ///< output folder ("" = write nothing)
  /// DEN (Method::Den from the k-means start, Method::Rden from a random one) or a baseline (train/app/method.h).
  TORCH_ARG(Method, method) = Method::Den;
  /// Number of bases; 0: the method's default (ACLS 3), else the capture's known number (the synthetic sphere's
  /// 3, a den synth capture's materials), else 9.
  TORCH_ARG(int64_t, n_c) = 0;
  /// DEN's start (InitMethod::Random is Method::Rden: resolve_start).
  TORCH_ARG(InitMethod, init) = InitMethod::KMeans;
  TORCH_ARG(int64_t, test_stride) = 8;   ///< one in every test_stride images held out (0: none)
  /// How the held-out images spread: "rotated" (one per row of a light grid, its column rotating) or "stride"
  /// (every test_stride-th image). See held_out_images.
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
  /// (trainer().seconds(), which sizes IO); elsewhere DEN keeps its own start. N > 0: N alternations on every
  /// training image, unvalidated (refused where it does not apply). 0: none. auto is the default (measured on
  /// DiLiGenT: docs/results.md).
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

/// Method by name (method_name, parse_method); InitMethod as "kmeans" or "random". Another name is refused,
/// naming what is expected.
void to_json(nlohmann::json& j, const Method& m);
void from_json(const nlohmann::json& j, Method& m);
void to_json(nlohmann::json& j, const InitMethod& m);
void from_json(const nlohmann::json& j, InitMethod& m);

/// RunOptions' fields that describe a fit: data, method, n_c, init, test_stride, test_split, keep_faulty_images,
/// auto_terms, drop_first, brdf and trainer (objects: train/options_json.h), exact_shadowing, dtype ("float32" or "float64"),
/// normal_noise_deg, general_model, texture_size, visibility, shadow_horizons, refine_weights, io_start ("auto"
/// or a count) and all_images. Not where the run writes nor how it runs: out, resume, progress, communicator.
void to_json(nlohmann::json& j, const RunOptions& o);
/// The keys present, over `o` as it is (get<RunOptions>(): the defaults).
void from_json(const nlohmann::json& j, RunOptions& o);

}  // namespace den
