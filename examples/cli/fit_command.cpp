// `den fit`: fit the DEN to a capture (a DiLiGenT folder, or the built-in synthetic sphere) and print metrics.
#include "commands.h"

#include <train/nc_select.h>
#include <train/run.h>

#include <iostream>

namespace den::cli {
namespace {
struct FitArgs {
  std::string data, out, init = "kmeans", method = "den", n_c = "default", dtype = "float32";
  // Defaults: a DiLiGenT object fits within 2 minutes on 2 cores (the budget stops it first).
  int64_t n_s = 90, epochs = 200, batch_size = 1024, test_stride = 8, drop_first = 0, plateau = 0;
  double seconds = 100, lr = 1e-2, lr_basis = 1e-2, smoothness = 0, light_holdout = 0.5, normal_noise = 0, nc_tolerance = 0.01;
  uint64_t seed = 0;
  bool resume = false, json = false, no_progress = false, no_shadowing = false, no_fresnel = false,
       exact_shadowing = false, general_model = false;
  int64_t checkpoint_epochs = 1;
  double checkpoint_seconds = 0;
};
}  // namespace

void add_fit_command(CLI::App& app, const GlobalOptions& global) {
  auto a = std::make_shared<FitArgs>();
  auto* cmd = app.add_subcommand("fit", "Fit the DEN (or a baseline) to a capture (default: the built-in synthetic sphere)");
  cmd->add_option("--method", a->method, "den, rden (random start), or a baseline: io, dsc, acls")
      ->check(CLI::IsMember(fit_methods()));
  cmd->add_option("--data", a->data,
                  "DiLiGenT folder (default: the built-in synthetic capture; builtin:colocated: its flash rig)");
  cmd->add_option("--out", a->out, "output folder: metrics.json, checkpoint, basis tables, weight map, images");
  cmd->add_option("--nc", a->n_c,
                  "number of basis BRDFs, or auto: sweep n_c on the held-out images and keep the smallest within "
                  "--nc-tolerance of the best (default: 9; the built-in capture's 3; ACLS 3)");
  cmd->add_option("--nc-tolerance", a->nc_tolerance, "--nc auto: relative held-out RMSE tolerance")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--epochs", a->epochs, "training epochs (total, a resumed run included); a baseline's iteration cap")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--seconds", a->seconds, "training time budget in seconds (0: none)")->check(CLI::NonNegativeNumber);
  cmd->add_option("--plateau", a->plateau, "stop when PSNR gained < 0.01 dB over this many epochs (0: never)");
  cmd->add_option("--init", a->init, "kmeans (DEN) or random (RDEN)")->check(CLI::IsMember({"kmeans", "random"}));
  cmd->add_option("--seed", a->seed, "seed of the initialisation, the batches and synthetic noise");
  cmd->add_option("--test-images", a->test_stride, "hold out every N-th image for evaluation (0: none)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--drop-first", a->drop_first, "drop the first N images (bear: 20)")->check(CLI::NonNegativeNumber);
  cmd->add_option("--batch-size", a->batch_size, "points per mini-batch")->check(CLI::PositiveNumber);
  cmd->add_option("--lr", a->lr, "Adam learning rate of the encoder")->check(CLI::PositiveNumber);
  cmd->add_option("--lr-basis", a->lr_basis, "Adam learning rate of B*, relative to its mean NDF value")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--light-holdout", a->light_holdout,
                  "DEN: hide each observation from the encoder with this probability per batch and score only the "
                  "hidden ones, so the weights must predict lights they did not see (0: the paper's loss)")
      ->check(CLI::Range(0.0, 0.95))
      ->capture_default_str();
  cmd->add_option("--smoothness", a->smoothness, "weight of the NDF smoothness prior (0: off)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--n-s", a->n_s, "NDF samples per basis table")->check(CLI::Range(2, 100000));
  cmd->add_flag("--no-shadowing", a->no_shadowing, "drop the shadowing term S (DESIGN.md 6)");
  cmd->add_flag("--no-fresnel", a->no_fresnel, "drop the Fresnel term F");
  cmd->add_flag("--exact-shadowing", a->exact_shadowing, "differentiate through S (slower) instead of Eq. 11");
  cmd->add_flag("--general-model", a->general_model,
                "fit a co-located capture with the general model (measures the co-located simplification)");
  cmd->add_option("--dtype", a->dtype, "float32 or float64")->check(CLI::IsMember({"float32", "float64"}));
  cmd->add_option("--normal-noise", a->normal_noise,
                  "perturb the normals' polar angles by uniform noise of this amplitude (degrees) before fitting")
      ->check(CLI::Range(0.0, 89.0));
  cmd->add_option("--checkpoint-epochs", a->checkpoint_epochs, "checkpoint every N epochs (0: not by count)");
  cmd->add_option("--checkpoint-seconds", a->checkpoint_seconds, "checkpoint every S seconds (0: not by time)");
  cmd->add_flag("--resume", a->resume, "continue from the checkpoint in --out");
  cmd->add_flag("--json", a->json, "print the metrics as one JSON line");
  cmd->add_flag("--no-progress", a->no_progress, "no progress output");
  cmd->callback([a, &global] {
    apply_threads(global);
    TORCH_CHECK(!a->resume || !a->out.empty(), "den fit: --resume needs --out (the folder holding the checkpoint)");
    auto trainer = TrainerOptions()
                       .epochs(a->epochs)
                       .seconds(a->seconds)
                       .plateau_epochs(a->plateau)
                       .batch_size(a->batch_size)
                       .lr(a->lr)
                       .lr_basis(a->lr_basis)
                       .smoothness(a->smoothness)
                       .light_holdout(a->light_holdout)
                       .seed(a->seed)
                       .checkpoint_epochs(a->checkpoint_epochs)
                       .checkpoint_seconds(a->checkpoint_seconds);
    const bool automatic = a->n_c == "auto";
    int64_t n_c = 0;
    if (!automatic && a->n_c != "default") {
      try {
        size_t used = 0;
        n_c = std::stoll(a->n_c, &used);
        TORCH_CHECK(used == a->n_c.size() && n_c >= 1, "");
      } catch (const std::exception&) {
        TORCH_CHECK(false, "den fit: --nc must be a positive integer or auto, got '", a->n_c, "'");
      }
    }
    auto options = RunOptions()
                       .data(a->data)
                       .out(a->out)
                       .method(a->method)
                       .n_c(n_c)
                       .init(a->init == "random" ? InitMethod::Random : InitMethod::KMeans)
                       .test_stride(a->test_stride)
                       .drop_first(a->drop_first)
                       .brdf(BrdfOptions().n_s(a->n_s).shadowing(!a->no_shadowing).fresnel(!a->no_fresnel))
                       .exact_shadowing(a->exact_shadowing)
                       .dtype(a->dtype == "float64" ? torch::kFloat64 : torch::kFloat32)
                       .normal_noise_deg(a->normal_noise)
                       .general_model(a->general_model)
                       .trainer(trainer)
                       .resume(a->resume)
                       .progress(!a->no_progress);
    nlohmann::json j;
    if (automatic) {
      TORCH_CHECK(!a->resume, "den fit: --resume does not apply to --nc auto");
      j = sweep_nc(options, NcSweepOptions().tolerance(a->nc_tolerance)).chosen_metrics;
    } else {
      j = run_fit(options);
    }
    j.erase("trace");
    j.erase("per_image");  // in metrics.json: one entry per image is too long for a line
    std::cout << (a->json ? j.dump() : j.dump(2)) << std::endl;
  });
}

}  // namespace den::cli
