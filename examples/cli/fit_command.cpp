// `den fit`: fit the DEN to a capture (a DiLiGenT folder, or the built-in synthetic sphere) and print metrics.
#include "commands.h"

#include <den/train/app/nc_select.h>
#include <den/train/app/run.h>
#include <den/util/interrupt.h>

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <sstream>
#include <string>

namespace den::cli {
namespace {
// Every default is the library's (RunOptions, TrainerOptions, BrdfOptions, NcSweepOptions): one source.
const RunOptions kRun;
const TrainerOptions& kTrain = kRun.trainer();
const BrdfOptions& kBrdf = kRun.brdf();

struct FitArgs {
  std::string data = kRun.data(), out = kRun.out(), method = method_name(kRun.method()), n_c = "default";
  std::string init = kRun.init() == InitMethod::Random ? "random" : "kmeans";
  std::string dtype = kRun.dtype() == torch::kFloat64 ? "float64" : "float32";
  int64_t n_s = kBrdf.n_s(), epochs = kTrain.epochs(), batch_size = kTrain.batch_size();
  int64_t test_stride = kRun.test_stride(), drop_first = kRun.drop_first(), plateau = kTrain.plateau_epochs();
  double seconds = kTrain.seconds(), lr = kTrain.lr(), lr_basis = kTrain.lr_basis();
  double smoothness = kTrain.smoothness(), light_holdout = kTrain.light_holdout(), lr_decay = kTrain.lr_decay();
  double normal_noise = kRun.normal_noise_deg(), nc_tolerance = NcSweepOptions().tolerance();
  uint64_t seed = kTrain.seed();
  bool resume = kRun.resume(), json = false, no_progress = !kRun.progress(), no_shadowing = !kBrdf.shadowing(),
       no_fresnel = !kBrdf.fresnel(), exact_shadowing = kRun.exact_shadowing(), general_model = kRun.general_model();
  int64_t checkpoint_epochs = kTrain.checkpoint_epochs(), texture_size = kRun.texture_size();
  bool no_visibility = !kRun.visibility(), all_images = kRun.all_images();
  bool no_shadow_horizons = !kRun.shadow_horizons(), no_refine_weights = !kRun.refine_weights();
  std::string io_start = kRun.io_start() == kIoStartAuto ? "auto" : std::to_string(kRun.io_start());
  bool keep_faulty = kRun.keep_faulty_images(), half_observations = kTrain.half_observations();
  std::string terms = kRun.auto_terms() ? "auto" : "given", test_split = kRun.test_split();
  double checkpoint_seconds = kTrain.checkpoint_seconds();
  double dist_timeout = CommunicatorOptions().timeout_seconds();
};
bool is_count(const std::string& v) {
  return !v.empty() && v.size() < 10 && std::all_of(v.begin(), v.end(), [](char c) { return c >= '0' && c <= '9'; });
}
int64_t parse_io_start(const std::string& v) { return v == "auto" ? kIoStartAuto : std::stoll(v); }
int64_t parse_nc(const std::string& text) {
  if (text == "default" || text == "auto") return 0;
  int64_t n_c = 0;
  try {
    size_t used = 0;
    n_c = std::stoll(text, &used);
    TORCH_CHECK(used == text.size() && n_c >= 1, "");
  } catch (const std::exception&) {
    TORCH_CHECK(false, "den fit: --nc must be a positive integer or auto, got '", text, "'");
  }
  return n_c;
}

/// The fit's figures in one line on stderr, after the JSON on stdout: what a person reads first.
void print_summary(const nlohmann::json& j, const std::string& out) {
  const auto number = [&](const char* key) {
    return j.contains(key) && j[key].is_number() ? j[key].get<double>() : NAN;
  };
  std::ostringstream s;
  s << std::fixed << std::setprecision(2) << "den fit: " << j.value("method", "den") << ", PSNR " << number("psnr_db")
    << " dB on " << j.value("n_train_images", 0) << " training images";
  if (j.value("n_test_images", 0) > 0)
    s << ", " << number("psnr_test_db") << " dB on " << j["n_test_images"] << " held out";
  s << ", " << std::setprecision(1) << number("seconds") << " s";
  if (!out.empty()) s << "; written to " << out;
  std::cerr << s.str() << std::endl;
}

void run_fit_command(const FitArgs& args, const GlobalOptions& global) {
  const FitArgs* a = &args;
  apply_threads(global);
  // Ctrl-C and SIGTERM stop the fit cleanly (den/util/interrupt.h): DEN after its current batch, with a
  // checkpoint that resumes exactly; a baseline after its current step, with its outputs. A second one ends the
  // process at once. The other commands keep the signals' default action.
  install_stop_handlers();
  TORCH_CHECK(!a->resume || !a->out.empty(), "den fit: --resume needs --out (the folder holding the checkpoint)");
  // Under torchrun (WORLD_SIZE > 1) den fit joins the process group its environment describes.
  const auto communicator = Communicator::from_process(CommunicatorOptions().timeout_seconds(a->dist_timeout));
  auto trainer = TrainerOptions(kTrain)
                     .epochs(a->epochs)
                     .seconds(a->seconds)
                     .plateau_epochs(a->plateau)
                     .batch_size(a->batch_size)
                     .lr(a->lr)
                     .lr_basis(a->lr_basis)
                     .smoothness(a->smoothness)
                     .light_holdout(a->light_holdout)
                     .lr_decay(a->lr_decay)
                     .half_observations(a->half_observations)
                     .seed(a->seed)
                     .checkpoint_epochs(a->checkpoint_epochs)
                     .checkpoint_seconds(a->checkpoint_seconds);
  const bool automatic = a->n_c == "auto";
  const int64_t n_c = parse_nc(a->n_c);
  auto options = RunOptions(kRun)
                     .data(a->data)
                     .out(a->out)
                     .method(parse_method(a->method, "den fit"))
                     .n_c(n_c)
                     .init(a->init == "random" ? InitMethod::Random : InitMethod::KMeans)
                     .test_stride(a->test_stride)
                     .test_split(a->test_split)
                     .keep_faulty_images(a->keep_faulty)
                     .auto_terms(a->terms == "auto")
                     .drop_first(a->drop_first)
                     .brdf(BrdfOptions(kBrdf).n_s(a->n_s).shadowing(!a->no_shadowing).fresnel(!a->no_fresnel))
                     .exact_shadowing(a->exact_shadowing)
                     .dtype(a->dtype == "float64" ? torch::kFloat64 : torch::kFloat32)
                     .normal_noise_deg(a->normal_noise)
                     .general_model(a->general_model)
                     .texture_size(a->texture_size)
                     .visibility(!a->no_visibility)
                     .shadow_horizons(!a->no_shadow_horizons)
                     .refine_weights(!a->no_refine_weights)
                     .io_start(parse_io_start(a->io_start))
                     .all_images(a->all_images)
                     .trainer(trainer)
                     .resume(a->resume)
                     .progress(!a->no_progress)
                     .communicator(communicator);
  nlohmann::json j;
  if (automatic) {
    TORCH_CHECK(!a->resume, "den fit: --resume does not apply to --nc auto");
    TORCH_CHECK(!communicator.distributed(), "den fit: --nc auto runs in one process (not under torchrun)");
    j = sweep_nc(options, NcSweepOptions().tolerance(a->nc_tolerance)).chosen_metrics;
  } else {
    j = run_fit(options);
  }
  if (!communicator.is_root()) return;  // rank 0 prints the metrics of the data-parallel fit
  j.erase("trace");
  j.erase("per_image");  // in metrics.json: one entry per image is too long for a line
  std::cout << (a->json ? j.dump() : j.dump(2)) << std::endl;
  if (!a->no_progress) print_summary(j, a->out);
}

/// How the capture is read and split: held-out images, faulty images, the model's terms chosen or given.
void add_capture_options(CLI::App& cmd, FitArgs& a) {
  cmd.add_option("--test-images", a.test_stride,
                 "hold out one image in N for evaluation, spread as --test-split says (0: none)")
      ->check(CLI::NonNegativeNumber);
  cmd.add_option("--test-split", a.test_split,
                 "how the held-out images spread: rotated (one per row of a light grid, the column rotating) or "
                 "stride (every N-th image)")
      ->check(CLI::IsMember({"rotated", "stride"}));
  cmd.add_option("--terms", a.terms,
                 "auto: choose visibility, S, F, the co-located form, n_s and n_c for this capture by short fits "
                 "scored on a validation split of the training images; given: as the other options say")
      ->check(CLI::IsMember({"auto", "given"}));
  refuse_renamed(cmd, "--model", "--terms");
  cmd.add_flag("--keep-faulty-images", a.keep_faulty,
               "keep images that no model term explains (default: found after a first short fit, reported and "
               "left out of training and scoring)");
  cmd.add_option("--drop-first", a.drop_first, "drop the first N images (DiLiGenT's bear: its first 20)")
      ->check(CLI::NonNegativeNumber);
}

/// DEN's optimiser: batches, learning rates and their decay, the light hold-out, the smoothness prior.
void add_training_options(CLI::App& cmd, FitArgs& a) {
  cmd.add_option("--batch-size", a.batch_size, "points per mini-batch")->check(CLI::PositiveNumber);
  cmd.add_option("--lr", a.lr, "Adam learning rate of the encoder")->check(CLI::PositiveNumber);
  cmd.add_option("--lr-basis", a.lr_basis, "Adam learning rate of B*, relative to its mean NDF value")
      ->check(CLI::PositiveNumber);
  cmd.add_option("--lr-decay", a.lr_decay,
                 "fraction of the run (by epochs or budget) over which both rates fall along a half cosine to a "
                 "small fraction of their value (0: constant)")
      ->check(CLI::Range(0.0, 1.0));
  cmd.add_option("--light-holdout", a.light_holdout,
                 "DEN: hide each observation from the encoder with this probability per batch and score only the "
                 "hidden ones, so the weights must predict lights they did not see (0: the paper's loss)")
      ->check(CLI::Range(0.0, 0.95));
  cmd.add_flag("--half-observations", a.half_observations,
               "DEN: train from the observations stored in half precision (half the bytes per epoch; the metrics "
               "use them as given)");
  cmd.add_option("--smoothness", a.smoothness, "weight of the NDF smoothness prior (0: off)")
      ->check(CLI::NonNegativeNumber);
}

/// The model's terms and precision, and what den adds to DEN's fit: cast shadows, the IO start, refined weights.
void add_model_options(CLI::App& cmd, FitArgs& a) {
  cmd.add_option("--n-s", a.n_s, "NDF samples per basis table")->check(CLI::Range(2, 100000));
  cmd.add_flag("--no-shadowing", a.no_shadowing, "drop the shadowing term S (docs/design.md 6)");
  cmd.add_flag("--no-fresnel", a.no_fresnel, "drop the Fresnel term F");
  cmd.add_flag("--exact-shadowing", a.exact_shadowing, "differentiate through S (slower) instead of Eq. 11");
  cmd.add_flag("--general-model", a.general_model,
               "fit a co-located capture with the general model (measures the co-located simplification)");
  cmd.add_option("--dtype", a.dtype, "float32 or float64")->check(CLI::IsMember({"float32", "float64"}));
  cmd.add_option("--normal-noise", a.normal_noise,
                 "perturb the normals' polar angles by uniform noise of this amplitude (degrees) before fitting")
      ->check(CLI::Range(0.0, 89.0));
  cmd.add_option("--texture-size", a.texture_size, "scene.json captures: texels per side of the UV atlas")
      ->check(CLI::Range(1, 16384));
  cmd.add_flag("--no-visibility", a.no_visibility,
               "no cast shadows: scene.json captures without Embree visibility, normal maps without the "
               "height field's shadow rays (measures what they are worth)");
  cmd.add_flag("--no-shadow-horizons", a.no_shadow_horizons,
               "normal maps: the height field's shadows only, without the horizon maps fitted to the training "
               "photographs' shadows (adopted by default where a validation split shows they predict shadows)");
  cmd.add_option("--io-start", a.io_start,
                 "DEN: start from IO's tables after the k-means start, IO within half the budget. auto: IO "
                 "validated by every 4th training image, its best-scoring tables kept only if they score better "
                 "than the k-means tables (den with a budget, one process; up to " +
                     std::to_string(kIoStartAutoAlternations) +
                     " alternations); N: N alternations, unvalidated; 0: the k-means tables")
      ->check([](const std::string& v) { return v == "auto" || is_count(v) ? "" : "a count >= 0 or auto"; });
  cmd.add_flag("--no-refine-weights", a.no_refine_weights,
               "den, rden: keep the encoder's blend weights, without the closing exact solve of each point's "
               "weights under the learnt bases (adopted by default where a validation split of the training "
               "images shows it predicts them better)");
}

/// What the fit writes and prints, its checkpoints, and the data-parallel run's patience.
void add_output_options(CLI::App& cmd, FitArgs& a) {
  cmd.add_flag("--all-images", a.all_images, "images/: every image's photo, rendering and error (default: three)");
  cmd.add_option("--checkpoint-epochs", a.checkpoint_epochs, "checkpoint every N epochs (0: not by count)");
  cmd.add_option("--checkpoint-seconds", a.checkpoint_seconds, "checkpoint every S seconds (0: not by time)");
  cmd.add_flag("--resume", a.resume, "continue from the checkpoint in --out");
  cmd.add_option("--dist-timeout", a.dist_timeout,
                 "under torchrun: seconds a rank waits for the others before the fit fails (a dead or hung rank)")
      ->check(CLI::PositiveNumber);
  add_json_flag(cmd, a.json);
  cmd.add_flag("--no-progress", a.no_progress, "no progress output");
}
}  // namespace

void add_fit_command(CLI::App& app, const GlobalOptions& global) {
  auto a = std::make_shared<FitArgs>();
  auto* cmd = app.add_subcommand("fit", "Fit the DEN (or a baseline) to a capture (default: the built-in synthetic sphere)");
  cmd->option_defaults()->always_capture_default();  // --help shows the library's defaults
  cmd->add_option("--method", a->method, "den, rden (random start), or a baseline: io, dsc, acls")
      ->check(CLI::IsMember(fit_methods()));
  cmd->add_option("--data", a->data,
                  "DiLiGenT folder, or a scene.json of a mesh capture (default: the built-in synthetic capture; builtin:colocated: its flash rig)");
  cmd->add_option("--out", a->out, "output folder: metrics.json, checkpoint, basis tables, weight map, images");
  cmd->add_option("--nc", a->n_c,
                  "number of basis BRDFs, or auto: sweep n_c on the held-out images and keep the smallest within "
                  "--nc-tolerance of the best (default: ACLS's fixed count; else the capture's own number of "
                  "materials where it has one, as the built-in sphere; else den's standard count)");
  cmd->add_option("--nc-tolerance", a->nc_tolerance, "--nc auto: relative held-out RMSE tolerance")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--epochs", a->epochs, "training epochs (total, a resumed run included); a baseline's iteration cap")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--seconds", a->seconds,
                  "time budget of the whole fit in seconds, k-means start and final encoding included (0: none)")
      ->check(CLI::NonNegativeNumber);
  std::ostringstream plateau;
  plateau << "stop when PSNR gained < " << kTrain.plateau_min_db() << " dB over this many epochs (0: never)";
  cmd->add_option("--plateau", a->plateau, plateau.str());
  cmd->add_option("--init", a->init, "kmeans (DEN) or random (RDEN)")->check(CLI::IsMember({"kmeans", "random"}));
  cmd->add_option("--seed", a->seed, "seed of the initialisation, the batches and synthetic noise");
  add_capture_options(*cmd, *a);
  add_training_options(*cmd, *a);
  add_model_options(*cmd, *a);
  add_output_options(*cmd, *a);
  cmd->callback([a, &global] { run_fit_command(*a, global); });
}

}  // namespace den::cli
