// `den fit`: fit the DEN to a capture (for now the built-in synthetic sphere) and print the result.
#include "commands.h"

#include <den/data/synthetic.h>
#include <train/ground_truth.h>
#include <train/init.h>
#include <train/trainer.h>

#include <nlohmann/json.hpp>

#include <iostream>

namespace den::cli {
namespace {
struct FitArgs {
  int64_t n_c = 3;
  int64_t epochs = 40;
  double seconds = 0;
  int64_t batch_size = 256;
  double lr = 1e-2;
  double lr_basis = 1e-2;
  uint64_t seed = 0;
  std::string init = "kmeans";
  bool json = false;
};

void run_fit(const FitArgs& a, const GlobalOptions& global) {
  apply_threads(global);
  // The built-in default: a DiLiGenT-like sphere of three known materials.
  auto capture = make_synthetic_capture(SyntheticOptions().n_c(3).seed(a.seed));
  const auto& obs = capture.obs;
  auto prepared = prepare(obs, capture.brdf, "synthetic capture");
  torch::manual_seed(a.seed);  // the encoder's Glorot initialisation
  auto model = Den(DenOptions(a.n_c, obs.channels()).brdf(capture.brdf).f0(capture.f0[0].item<double>()));
  auto init = initialise_basis(obs, prepared, a.n_c, capture.f0[0].item<double>(),
                               InitOptions().seed(a.seed).method(a.init == "random" ? InitMethod::Random
                                                                                    : InitMethod::KMeans));
  model->set_basis(init.B);
  const double psnr_init = psnr_from_mse(evaluate_mse(model, prepared, 4096));
  auto result = fit(model, prepared, TrainerOptions().epochs(a.epochs).seconds(a.seconds).batch_size(a.batch_size)
                                         .lr(a.lr).lr_basis(a.lr_basis).seed(a.seed),
                    [&](const EpochLog& l) {
                      std::cerr << "epoch " << l.epoch << "  loss " << l.loss << "  psnr " << l.psnr_db << " dB  "
                                << l.seconds << " s\n";
                    });
  nlohmann::json out = {{"data", "synthetic"},          {"method", "den"},
                        {"n_c", a.n_c},                 {"n_points", obs.n_p()},
                        {"n_images", obs.m()},          {"epochs", result.epochs},
                        {"seconds", result.seconds},    {"psnr_init_db", psnr_init},
                        {"psnr_db", result.psnr_db},    {"rmse", std::sqrt(result.loss)},
                        {"threads", at::get_num_threads()}};
  if (a.n_c == capture.z_true.size(1)) {
    torch::NoGradGuard no_grad;
    auto z = model->encode(prepared);
    auto m = match_bases(z, capture.z_true, model->rp->B.detach(), capture.B_true);
    out["ground_truth"] = {{"z_mae", m.z_mae}, {"kd_rel_err", m.kd_rel_err}, {"ks_rel_err", m.ks_rel_err}};
  }
  if (a.json) {
    std::cout << out.dump() << std::endl;
  } else {
    std::cout << out.dump(2) << std::endl;
  }
}
}  // namespace

void add_fit_command(CLI::App& app, const GlobalOptions& global) {
  auto args = std::make_shared<FitArgs>();
  auto* cmd = app.add_subcommand("fit", "Fit the DEN to a capture (default: the built-in synthetic sphere)");
  cmd->add_option("--nc", args->n_c, "number of basis BRDFs")->check(CLI::PositiveNumber);
  cmd->add_option("--epochs", args->epochs, "training epochs")->check(CLI::NonNegativeNumber);
  cmd->add_option("--seconds", args->seconds, "wall-clock budget (0: none)")->check(CLI::NonNegativeNumber);
  cmd->add_option("--batch-size", args->batch_size, "points per mini-batch")->check(CLI::PositiveNumber);
  cmd->add_option("--lr", args->lr, "Adam learning rate of the encoder")->check(CLI::PositiveNumber);
  cmd->add_option("--lr-basis", args->lr_basis, "Adam learning rate of B*, relative to its mean NDF value")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--seed", args->seed, "seed of the data noise, the initialisation and the batches");
  cmd->add_option("--init", args->init, "kmeans (DEN) or random (RDEN)")->check(CLI::IsMember({"kmeans", "random"}));
  cmd->add_flag("--json", args->json, "print one JSON line");
  cmd->callback([args, &global] { run_fit(*args, global); });
}

}  // namespace den::cli
