// `den fit`: fit the DEN to a capture (a DiLiGenT folder, or the built-in synthetic sphere) and print metrics.
#include "commands.h"

#include <train/run.h>

#include <iostream>

namespace den::cli {
namespace {
struct FitArgs {
  std::string data, out, init = "kmeans";
  // Defaults: a DiLiGenT object fits within 2 minutes on 2 cores (the budget stops it first).
  int64_t n_c = 0, epochs = 200, batch_size = 1024, test_stride = 8, drop_first = 0, plateau = 0;
  double seconds = 100, lr = 1e-2, lr_basis = 1e-2, smoothness = 0;
  uint64_t seed = 0;
  bool resume = false, json = false, no_progress = false;
  int64_t checkpoint_epochs = 1;
  double checkpoint_seconds = 0;
};
}  // namespace

void add_fit_command(CLI::App& app, const GlobalOptions& global) {
  auto a = std::make_shared<FitArgs>();
  auto* cmd = app.add_subcommand("fit", "Fit the DEN to a capture (default: the built-in synthetic sphere)");
  cmd->add_option("--data", a->data, "DiLiGenT folder (default: the built-in synthetic capture)");
  cmd->add_option("--out", a->out, "output folder: metrics.json, checkpoint, basis tables, weight map, images");
  cmd->add_option("--nc", a->n_c, "number of basis BRDFs (default: 9; the built-in capture's 3)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--epochs", a->epochs, "training epochs (total, a resumed run included)")->check(CLI::NonNegativeNumber);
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
  cmd->add_option("--smoothness", a->smoothness, "weight of the NDF smoothness prior (0: off)")
      ->check(CLI::NonNegativeNumber);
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
                       .seed(a->seed)
                       .checkpoint_epochs(a->checkpoint_epochs)
                       .checkpoint_seconds(a->checkpoint_seconds);
    auto j = run_fit(RunOptions()
                         .data(a->data)
                         .out(a->out)
                         .n_c(a->n_c)
                         .init(a->init == "random" ? InitMethod::Random : InitMethod::KMeans)
                         .test_stride(a->test_stride)
                         .drop_first(a->drop_first)
                         .trainer(trainer)
                         .resume(a->resume)
                         .progress(!a->no_progress));
    std::cout << (a->json ? j.dump() : j.dump(2)) << std::endl;
  });
}

}  // namespace den::cli
