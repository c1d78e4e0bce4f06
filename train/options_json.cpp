#include <den/train/options_json.h>

namespace den {
// DenOptions::encoder_input by name.
void to_json(nlohmann::json& j, const EncoderInput& e) { j = e == EncoderInput::Scaled ? "scaled" : "log_centered"; }

void from_json(const nlohmann::json& j, EncoderInput& e) {
  const auto name = j.get<std::string>();
  TORCH_CHECK(name == "log_centered" || name == "scaled", "encoder_input must be log_centered or scaled, got '",
              name, "'");
  e = name == "scaled" ? EncoderInput::Scaled : EncoderInput::LogCentered;
}

namespace {
// Each struct's fields, named once: `visit(key, field)` for every field its JSON holds (to_json visits a copy).
template <typename Visit>
void brdf_fields(BrdfOptions& o, Visit&& visit) {
  visit("n_s", o.n_s());
  visit("n_t", o.n_t());
  visit("shadowing", o.shadowing());
  visit("fresnel", o.fresnel());
  visit("colocated", o.colocated());
}

template <typename Visit>
void den_fields(DenOptions& o, Visit&& visit) {
  visit("encoder_input", o.encoder_input());
  visit("encoder_input_scale", o.encoder_input_scale());
  visit("trainable_dm", o.trainable_dm());
  visit("exact_shadowing", o.reprojection().exact_shadowing());
}

template <typename Visit>
void trainer_fields(TrainerOptions& o, Visit&& visit) {
  visit("epochs", o.epochs());
  visit("seconds", o.seconds());
  visit("plateau_epochs", o.plateau_epochs());
  visit("plateau_min_db", o.plateau_min_db());
  visit("batch_size", o.batch_size());
  visit("lr", o.lr());
  visit("lr_basis", o.lr_basis());
  visit("seed", o.seed());
  visit("smoothness", o.smoothness());
  visit("light_holdout", o.light_holdout());
  visit("lr_decay", o.lr_decay());
  visit("half_observations", o.half_observations());
  visit("checkpoint_epochs", o.checkpoint_epochs());
  visit("checkpoint_seconds", o.checkpoint_seconds());
}

template <typename Options, typename Fields>
void write_fields(nlohmann::json& j, Options o, Fields fields) {
  j = nlohmann::json::object();
  fields(o, [&](const char* key, const auto& field) { j[key] = field; });
}

template <typename Options, typename Fields>
void read_fields(const nlohmann::json& j, Options& o, Fields fields) {
  TORCH_CHECK(j.is_object(), "options: expected a JSON object, got ", j.dump());
  fields(o, [&](const char* key, auto& field) { read_field(j, key, field); });
}
}  // namespace

void to_json(nlohmann::json& j, const BrdfOptions& o) { write_fields(j, o, [](auto& s, auto&& v) { brdf_fields(s, v); }); }
void from_json(const nlohmann::json& j, BrdfOptions& o) { read_fields(j, o, [](auto& s, auto&& v) { brdf_fields(s, v); }); }
void to_json(nlohmann::json& j, const DenOptions& o) { write_fields(j, o, [](auto& s, auto&& v) { den_fields(s, v); }); }
void from_json(const nlohmann::json& j, DenOptions& o) { read_fields(j, o, [](auto& s, auto&& v) { den_fields(s, v); }); }
void to_json(nlohmann::json& j, const TrainerOptions& o) {
  write_fields(j, o, [](auto& s, auto&& v) { trainer_fields(s, v); });
}
void from_json(const nlohmann::json& j, TrainerOptions& o) {
  read_fields(j, o, [](auto& s, auto&& v) { trainer_fields(s, v); });
}

nlohmann::json pick(const nlohmann::json& j, std::initializer_list<const char*> keys) {
  auto out = nlohmann::json::object();
  for (const char* key : keys) out[key] = j.at(key);
  return out;
}

}  // namespace den
