// `den eval`: recompute the metrics of a saved model (a `den fit --out` folder) and print them as JSON.
#include "commands.h"

#include <den/train/app/run.h>

#include <iostream>

namespace den::cli {

void add_eval_command(CLI::App& app, const GlobalOptions& global) {
  auto model = std::make_shared<std::string>();
  auto data = std::make_shared<std::string>();
  auto* cmd = app.add_subcommand("eval", "Recompute the metrics of a saved model and print them as JSON");
  cmd->add_option("--model", *model, "output folder of den fit --out, or a .glb of den export")->required();
  cmd->add_option("--data", *data, "DiLiGenT folder (default: the data the model was fitted to)");
  add_json_flag(*cmd);
  cmd->callback([model, data, &global] {
    apply_threads(global);
    std::cout << run_eval(*model, *data).dump() << std::endl;
  });
}

}  // namespace den::cli
