// A den fit output folder read back (train/app/run.h, load_saved_model: what den eval, relight and export read).
// At start the harness fits the tiny DiLiGenT folder for a few epochs into an output folder; each input then
// replaces its model.json (first byte even) or its checkpoint.pt (odd) before loading the folder.
#include "fuzz_capture_folder.h"

#include <den/train/app/run.h>

namespace {
std::filesystem::path capture, fit;
std::string model_json, checkpoint;
}  // namespace

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
  capture = den::fuzz::tiny_diligent_folder();
  fit = den::fuzz::scratch() / "fit";
  den::run_fit(den::RunOptions()
                   .data(capture.string())
                   .out(fit.string())
                   .n_c(2)
                   .progress(false)
                   .trainer(den::TrainerOptions().epochs(2).seconds(0)));
  model_json = den::fuzz::read_bytes(fit / "model.json");
  checkpoint = den::fuzz::read_bytes(fit / "checkpoint.pt");
  // seeds: the valid files, with their selector byte
  den::fuzz::write_seed(*argc, *argv, "seed-model-json", std::string(1, '\0') + model_json);
  den::fuzz::write_seed(*argc, *argv, "seed-checkpoint", std::string(1, '\1') + checkpoint);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const bool json = data[0] % 2 == 0;
  const auto path = fit / (json ? "model.json" : "checkpoint.pt");
  den::fuzz::write_bytes(path, data + 1, size - 1);
  den::fuzz::expect_clean(path, [&] { den::load_saved_model(fit.string(), capture.string()); });
  const auto& o = json ? model_json : checkpoint;
  den::fuzz::write_bytes(path, reinterpret_cast<const uint8_t*>(o.data()), o.size());
  return 0;
}
