#pragma once
// The JSON form of the options structs below train/app (nlohmann's ADL to_json and from_json): one home for
// each struct's field names, read by the checkpoint fingerprint (train/fingerprint.h), model.json and
// metrics.json. to_json writes every field that describes a fit; from_json starts from the struct as it is
// (default-constructed by get<T>()) and reads the keys present, so the defaults are the struct's own.
#include <den/brdf/brdf_options.h>
#include <den/modules/den.h>
#include <den/train/trainer.h>

#include <nlohmann/json.hpp>

namespace den {

/// n_s, n_t, shadowing, fresnel, colocated.
void to_json(nlohmann::json& j, const BrdfOptions& o);
void from_json(const nlohmann::json& j, BrdfOptions& o);

/// DenOptions::encoder_input by name: "log_centered" or "scaled" (another name is refused).
void to_json(nlohmann::json& j, const EncoderInput& e);
void from_json(const nlohmann::json& j, EncoderInput& e);

/// n_c, channels, brdf (an object), f0, encoder_input ("log_centered" or "scaled"), encoder_input_scale,
/// trainable_dm, exact_shadowing. (No default constructor: read into a struct with `j.get_to(options)`.)
void to_json(nlohmann::json& j, const DenOptions& o);
void from_json(const nlohmann::json& j, DenOptions& o);

/// epochs, seconds, plateau_epochs, plateau_min_db, batch_size, lr, lr_basis, seed, smoothness, light_holdout,
/// lr_decay, half_observations, checkpoint_epochs, checkpoint_seconds. Not the run's plumbing: the checkpoint's
/// path, resume, the fingerprint and the data-parallel set-up.
void to_json(nlohmann::json& j, const TrainerOptions& o);
void from_json(const nlohmann::json& j, TrainerOptions& o);

/// The entries `keys` of the object `j` (each must be there): a subset of a to_json.
nlohmann::json pick(const nlohmann::json& j, std::initializer_list<const char*> keys);

/// The field (a TORCH_ARG's reference, e.g. o.n_s()) read from `j`'s `key` if present: from_json's step.
template <typename T>
void read_field(const nlohmann::json& j, const char* key, T& field) {
  if (j.contains(key)) j.at(key).get_to(field);
}

}  // namespace den
