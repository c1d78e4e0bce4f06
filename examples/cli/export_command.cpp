// `den export`: a saved model as a binary glTF file (train/app/export.h); prints the summary as JSON.
#include "commands.h"

#include <den/train/app/export.h>

#include <iostream>

namespace den::cli {

void add_export_command(CLI::App& app, const GlobalOptions& global) {
  auto o = std::make_shared<ExportOptions>();
  auto* cmd = app.add_subcommand("export", "Write a saved model as a binary glTF file (.glb) for viewers and den");
  cmd->add_option("--model", o->model(), "output folder of den fit --out")->required();
  cmd->add_option("--data", o->data(), "the capture (default: the one the model was fitted to)");
  cmd->add_option("--gltf", o->gltf(), "the .glb file to write")->required();
  add_json_flag(*cmd);
  cmd->callback([o, &global] {
    apply_threads(global);
    std::cout << run_export(*o).dump() << std::endl;
  });
}

}  // namespace den::cli
