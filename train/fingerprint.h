#pragma once
// The fingerprint of a training run (what a resumed run must match: train/checkpoint.h), built from the options'
// JSON (train/options_json.h). Its text is what checkpoints hold, so it stays the same for the same options:
// every value as it has always been written, and the keys of options added since absent while they are off.
#include <den/train/trainer.h>

#include <nlohmann/json.hpp>

#include <initializer_list>
#include <string>

namespace den {

/// A JSON value as a fingerprint holds it: integers in decimal, booleans as "1" or "0", doubles to 17
/// significant digits, strings as they are, anything else as its JSON text.
std::string fingerprint_text(const nlohmann::json& value);

/// The entries `keys` of the JSON object `j` (each must be there) into `f`, as fingerprint_text.
void add_to_fingerprint(Fingerprint& f, const nlohmann::json& j, std::initializer_list<const char*> keys);

/// What fit() resumes by: options.fingerprint() (the caller's keys), "data" (TrainerOptions::parallel's hash of
/// all the data, else `data`'s), the model's options (n_c, channels, f0, trainable_dm, exact_shadowing, its
/// BrdfOptions and the dtype of B*) and the trainer's that shape the optimisation (batch_size, the rates, seed,
/// smoothness; light_holdout, lr_decay and half observations only when on).
Fingerprint training_fingerprint(const Den& model, const ObservationSource& data, const TrainerOptions& options);

}  // namespace den
