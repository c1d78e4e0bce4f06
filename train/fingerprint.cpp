#include <den/train/fingerprint.h>

#include <den/train/options_json.h>

#include <sstream>

namespace den {

std::string fingerprint_text(const nlohmann::json& v) {
  if (v.is_string()) return v.get<std::string>();
  if (v.is_boolean()) return v.get<bool>() ? "1" : "0";
  if (v.is_number_unsigned()) return std::to_string(v.get<uint64_t>());
  if (v.is_number_integer()) return std::to_string(v.get<int64_t>());
  if (v.is_number_float()) {
    std::ostringstream os;
    os.precision(17);
    os << v.get<double>();
    return os.str();
  }
  return v.dump();
}

void add_to_fingerprint(Fingerprint& f, const nlohmann::json& j, std::initializer_list<const char*> keys) {
  for (const char* key : keys) f[key] = fingerprint_text(j.at(key));
}

Fingerprint training_fingerprint(const Den& model, const ObservationSource& data, const TrainerOptions& o) {
  Fingerprint f = o.fingerprint();
  f["data"] = !o.parallel().data_hash.empty() ? o.parallel().data_hash : data.hash();
  const nlohmann::json den = model->options;
  add_to_fingerprint(f, {{"n_c", model->n_c()}, {"channels", model->channels()}, {"f0", model->svbrdf().given_f0()}},
                     {"n_c", "channels", "f0"});
  add_to_fingerprint(f, den, {"trainable_dm", "exact_shadowing"});
  add_to_fingerprint(f, model->svbrdf().options(), {"n_s", "n_t", "shadowing", "fresnel", "colocated"});
  f["dtype"] = c10::toString(model->rp->B.scalar_type());
  const nlohmann::json trainer = o;
  add_to_fingerprint(f, trainer, {"batch_size", "lr", "lr_basis", "seed", "smoothness"});
  // Absent while off, so that checkpoints written before these options existed still resume.
  if (o.light_holdout() > 0) add_to_fingerprint(f, trainer, {"light_holdout"});
  if (o.lr_decay() > 0) add_to_fingerprint(f, trainer, {"lr_decay"});
  if (o.half_observations()) f["observations"] = "half";
  return f;
}

}  // namespace den
