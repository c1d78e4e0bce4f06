// `den relight`: render a saved model under new light (train/app/relight.h) and print the summary as JSON.
#include "commands.h"

#include <den/train/app/relight.h>

#include <iostream>

namespace den::cli {

void add_relight_command(CLI::App& app, const GlobalOptions& global) {
  auto o = std::make_shared<RelightOptions>();
  auto env_samples = std::make_shared<int64_t>(o->render().spp());
  auto primary = std::make_shared<int64_t>(o->render().samples_per_pixel());
  auto seed = std::make_shared<uint64_t>(o->render().seed());
  auto* cmd = app.add_subcommand("relight", "Render a saved model under new lights or an environment map");
  cmd->add_option("--model", o->model(), "output folder of den fit --out, or a .glb of den export")->required();
  cmd->add_option("--data", o->data(), "the capture (default: the one the model was fitted to)");
  cmd->add_option("--out", o->out(), "output folder")->required();
  cmd->add_option("--view", o->view(), "capture image K: its camera, and its light unless --light/--envmap")
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--held-out", o->held_out(), "every held-out image of the fit, each against its photograph");
  cmd->add_option("--camera", o->camera(), "camera JSON (as scene.json's images[j].camera)");
  cmd->add_option("--light", o->light(), "light JSON: one light or an array (as scene.json's images[j].light)");
  cmd->add_option("--envmap", o->envmap(), "lat-long environment map (.exr or .hdr)");
  cmd->add_option("--env-samples", *env_samples, "environment samples per pixel");
  refuse_renamed(*cmd, "--spp", "--env-samples");
  cmd->add_option("--samples-per-pixel", *primary, "primary rays per pixel (a square)");
  cmd->add_option("--seed", *seed, "random sequence of the environment samples");
  cmd->add_option("--turntable", o->turntable(), "frames of a turntable of the first image (0: none)");
  add_json_flag(*cmd);
  cmd->callback([o, env_samples, primary, seed, &global] {
    apply_threads(global);
    auto options = *o;
    options.render(RenderOptions().spp(*env_samples).samples_per_pixel(*primary).seed(*seed));
    std::cout << run_relight(options).dump() << std::endl;
  });
}

}  // namespace den::cli
