// Checkpoints (train/checkpoint.h): what den fit --resume and den eval read. The harness makes a valid
// checkpoint of a small model at start and writes it into the corpus folder (the first folder on the command
// line) as a seed, then loads each input into the same model, optimiser and generator, both ways den does.
#include "fuzz_support.h"

#include <den/train/checkpoint.h>

#include <ATen/CPUGeneratorImpl.h>
#include <torch/torch.h>

#include <memory>

namespace {

struct State {
  den::Den model{den::TabulatedSvbrdf::neutral(3, 3)};
  std::unique_ptr<torch::optim::Adam> optimiser;
  at::Generator generator = at::detail::createCPUGenerator(7);
  den::Fingerprint fingerprint{{"data", "0123456789abcdef"}, {"n_c", "3"}};
};
State* state = nullptr;

}  // namespace

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
  state = new State;
  state->optimiser = std::make_unique<torch::optim::Adam>(state->model->parameters(), torch::optim::AdamOptions(1e-3));
  {  // one step, so that the optimiser has state to save
    auto loss = torch::zeros({});
    for (auto& p : state->model->parameters()) loss = loss + p.square().sum();
    loss.backward();
    state->optimiser->step();
  }
  den::CheckpointMeta meta;
  meta.epoch = 1;
  meta.loss_history = {0.5};
  meta.seconds_history = {0.1};
  meta.fingerprint = state->fingerprint;
  const auto seed = den::fuzz::scratch() / "seed.pt";
  den::save_checkpoint(seed.string(), state->model, *state->optimiser, state->generator, meta);
  den::fuzz::write_seed(*argc, *argv, "seed-checkpoint.pt", den::fuzz::read_bytes(seed));
  meta.cursor.order = torch::randperm(10, torch::kInt64);  // a checkpoint of an epoch stopped part-way
  meta.cursor.next = 4;
  meta.cursor.values = 12;
  den::save_checkpoint(seed.string(), state->model, *state->optimiser, state->generator, meta);
  den::fuzz::write_seed(*argc, *argv, "seed-checkpoint-cursor.pt", den::fuzz::read_bytes(seed));
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = den::fuzz::scratch() / "checkpoint.pt";
  den::fuzz::write_bytes(path, data, size);
  den::fuzz::expect_clean(path, [&] {
    den::load_checkpoint(path.string(), state->model, *state->optimiser, state->generator, state->fingerprint);
  });
  den::fuzz::expect_clean(path, [&] { den::load_model_state(path.string(), state->model); });
  return 0;
}
