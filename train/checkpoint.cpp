#include <den/train/checkpoint.h>
#include <den/util/tensor_options.h>

#include <den/io/files.h>
#include <den/util/checks.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <fstream>
#include <sstream>

namespace den {
namespace {
std::string encode(const Fingerprint& f) {
  std::ostringstream os;
  for (const auto& [k, v] : f) os << k << '\x1f' << v << '\x1e';
  return os.str();
}

Fingerprint decode(const std::string& s) {
  Fingerprint f;
  size_t pos = 0;
  while (pos < s.size()) {
    const size_t sep = s.find('\x1f', pos), end = s.find('\x1e', pos);
    if (sep == std::string::npos || end == std::string::npos) break;
    f[s.substr(pos, sep - pos)] = s.substr(sep + 1, end - sep - 1);
    pos = end + 1;
  }
  return f;
}

torch::Tensor to_tensor(const std::vector<double>& v) {
  return torch::tensor(v.empty() ? std::vector<double>{} : v, torch::kFloat64);
}

}  // namespace


namespace {

/// A refusal naming the checkpoint.
[[noreturn]] void refuse(const std::string& path, const std::string& why) {
  TORCH_CHECK(false, "checkpoint ", path, " is not a whole den checkpoint of this model: ", why,
              "; nothing was loaded");
}

torch::serialize::InputArchive open_archive(const std::string& path) {
  TORCH_CHECK(is_regular_file(path) && std::ifstream(path).good(), "checkpoint ", path,
              " does not exist or cannot be read");
  torch::serialize::InputArchive archive;
  try {
    archive.load_from(path);
  } catch (const c10::Error& e) {
    refuse(path, std::string("not a readable archive (") + e.what_without_backtrace() + ")");
  }
  return archive;
}

torch::Tensor read_tensor(torch::serialize::InputArchive& archive, const std::string& path, const std::string& key,
                          torch::ScalarType dtype, int64_t dim) {
  torch::Tensor t;
  try {
    if (!archive.try_read(key, t)) refuse(path, "the field '" + key + "' is missing");
  } catch (const c10::Error& e) {
    refuse(path, "the field '" + key + "' cannot be read (" + e.what_without_backtrace() + ")");
  }
  if (!t.defined() || t.scalar_type() != dtype || (dim >= 0 && t.dim() != dim))
    refuse(path, "the field '" + key + "' is not a " + std::to_string(dim) + "-d " + c10::toString(dtype) +
                     " tensor");
  return t.contiguous();
}

torch::serialize::InputArchive read_archive(torch::serialize::InputArchive& archive, const std::string& path,
                                            const std::string& key) {
  torch::serialize::InputArchive inner;
  try {
    if (!archive.try_read(key, inner)) refuse(path, "the section '" + key + "' is missing");
  } catch (const c10::Error& e) {
    refuse(path, "the section '" + key + "' cannot be read (" + e.what_without_backtrace() + ")");
  }
  return inner;
}

std::string bytes_of(const std::function<void(torch::serialize::OutputArchive&)>& save) {
  torch::serialize::OutputArchive archive;
  save(archive);
  std::ostringstream bytes;
  archive.save_to(bytes);
  return bytes.str();
}

torch::serialize::InputArchive archive_of(const std::string& bytes) {
  torch::serialize::InputArchive archive;
  std::istringstream in(bytes);
  archive.load_from(in);
  return archive;
}

/// The model's tensors by name: what a checkpoint must hold, shape for shape.
std::vector<std::pair<std::string, torch::Tensor>> model_tensors(Den& model) {
  std::vector<std::pair<std::string, torch::Tensor>> all;
  for (const auto& p : model->named_parameters()) all.emplace_back(p.key(), p.value());
  for (const auto& b : model->named_buffers()) all.emplace_back(b.key(), b.value());
  return all;
}

/// The model's parameters and buffers from `section`, all or nothing: loaded into the model, then checked
/// against the shapes and dtypes it had (and for finite values); on any failure the model is put back.
void load_model_section(torch::serialize::InputArchive& section, const std::string& path, Den& model) {
  std::vector<std::pair<std::vector<int64_t>, torch::ScalarType>> before;
  for (const auto& [name, t] : model_tensors(model)) before.emplace_back(t.sizes().vec(), t.scalar_type());
  const std::string backup = bytes_of([&](auto& a) { model->save(a); });
  auto restore = [&] {
    auto a = archive_of(backup);
    model->load(a);
  };
  std::string why;
  try {
    model->load(section);
    const auto after = model_tensors(model);
    for (size_t k = 0; k < after.size() && why.empty(); ++k) {
      const auto& [name, t] = after[k];
      if (t.sizes().vec() != before[k].first || t.scalar_type() != before[k].second)
        why = "the model's " + name + " is " + shape_string(t) + " " + c10::toString(t.scalar_type()) +
              ", expected " + c10::str(c10::IntArrayRef(before[k].first)) + " " + c10::toString(before[k].second);
      else if (t.is_floating_point() && !torch::isfinite(t).all().item<bool>())
        why = "the model's " + name + " holds NaN or Inf";
    }
  } catch (const c10::Error& e) {
    why = std::string("its model section does not fit this model (") + e.what_without_backtrace() + ")";
  }
  if (!why.empty()) {
    restore();
    refuse(path, why);
  }
}

/// Adam's state of each parameter must match it (shape and dtype, finite, a step count >= 0).
std::string check_optimiser_state(torch::optim::Optimizer& optimiser) {
  auto& state = optimiser.state();
  for (auto& group : optimiser.param_groups()) {
    for (auto& p : group.params()) {
      auto it = state.find(c10::guts::to_string(p.unsafeGetTensorImpl()));
      if (it == state.end()) continue;  // no step taken for it yet
      auto* adam = dynamic_cast<torch::optim::AdamParamState*>(it->second.get());
      if (adam == nullptr) return "an optimiser state is not Adam's";
      for (const auto* t : {&adam->exp_avg(), &adam->exp_avg_sq()}) {
        if (!t->defined() || t->sizes() != p.sizes() || t->scalar_type() != p.scalar_type())
          return "an optimiser moment does not match its parameter's shape " + shape_string(p);
        if (!torch::isfinite(*t).all().item<bool>()) return "an optimiser moment holds NaN or Inf";
      }
      if (adam->step() < 0) return "an optimiser step count is negative";
    }
  }
  return "";
}

void load_optimiser_section(torch::serialize::InputArchive& section, const std::string& path,
                            torch::optim::Optimizer& optimiser) {
  const std::string backup = bytes_of([&](auto& a) { optimiser.save(a); });
  std::string why;
  try {
    optimiser.load(section);
    why = check_optimiser_state(optimiser);
  } catch (const c10::Error& e) {
    why = std::string("its optimiser section does not fit this model (") + e.what_without_backtrace() + ")";
  }
  if (!why.empty()) {
    auto a = archive_of(backup);
    optimiser.load(a);
    refuse(path, why);
  }
}

std::vector<double> read_history(torch::serialize::InputArchive& archive, const std::string& path,
                                 const std::string& key, int64_t epochs) {
  auto t = read_tensor(archive, path, key, torch::kFloat64, 1);
  if (t.numel() != epochs)
    refuse(path, "'" + key + "' has " + std::to_string(t.numel()) + " entries for " + std::to_string(epochs) +
                     " epochs");
  if (!torch::isfinite(t).all().item<bool>()) refuse(path, "'" + key + "' holds NaN or Inf");
  return to_vector(t);
}

double read_scalar(torch::serialize::InputArchive& archive, const std::string& path, const std::string& key) {
  auto t = read_tensor(archive, path, key, torch::kFloat64, 0);
  const double v = t.item<double>();
  if (!std::isfinite(v) || v < 0) refuse(path, "'" + key + "' is " + std::to_string(v) + ", expected >= 0");
  return v;
}

}  // namespace

void save_checkpoint(const std::string& path, Den& model, torch::optim::Optimizer& optimiser,
                     const at::Generator& generator, const CheckpointMeta& meta) {
  const std::string bytes = bytes_of([&](torch::serialize::OutputArchive& archive) {
    torch::serialize::OutputArchive model_archive, optim_archive;
    model->save(model_archive);
    optimiser.save(optim_archive);
    archive.write("model", model_archive);
    archive.write("optimiser", optim_archive);
    archive.write("rng", generator.get_state());
    archive.write("epoch", torch::tensor(meta.epoch, torch::kInt64));
    archive.write("seconds", torch::tensor(meta.seconds, torch::kFloat64));
    archive.write("basis_lr", torch::tensor(meta.basis_lr, torch::kFloat64));
    archive.write("loss_history", to_tensor(meta.loss_history));
    archive.write("seconds_history", to_tensor(meta.seconds_history));
    archive.write("fingerprint", c10::IValue(encode(meta.fingerprint)));
    if (meta.cursor.active()) {
      archive.write("cursor_order", meta.cursor.order);
      archive.write("cursor_next", torch::tensor(meta.cursor.next, torch::kInt64));
      archive.write("cursor_sse", torch::tensor(meta.cursor.sse, torch::kFloat64));
      archive.write("cursor_values", torch::tensor(meta.cursor.values, torch::kInt64));
    }
  });
  // In memory first, then one checked, synced write and a rename (den/io/files.h): a full disk or a kill at any
  // moment leaves the previous checkpoint whole.
  write_file_atomically(path, bytes);
}

CheckpointMeta load_checkpoint(const std::string& path, Den& model, torch::optim::Optimizer& optimiser,
                               at::Generator& generator, const Fingerprint& expected) {
  auto archive = open_archive(path);
  c10::IValue fp;
  try {
    if (!archive.try_read("fingerprint", fp)) refuse(path, "the field 'fingerprint' is missing");
  } catch (const c10::Error& e) {
    refuse(path, std::string("the field 'fingerprint' cannot be read (") + e.what_without_backtrace() + ")");
  }
  if (!fp.isString()) refuse(path, "the field 'fingerprint' is not a string");
  const Fingerprint stored = decode(fp.toStringRef());
  std::ostringstream diff;
  for (const auto& [k, v] : expected) {
    auto it = stored.find(k);
    if (it == stored.end()) {
      diff << "\n  " << k << ": not in the checkpoint, now " << v;
    } else if (it->second != v) {
      diff << "\n  " << k << ": checkpoint " << it->second << ", now " << v;
    }
  }
  for (const auto& [k, v] : stored)
    if (!expected.count(k)) diff << "\n  " << k << ": checkpoint " << v << ", not set now";
  TORCH_CHECK(diff.str().empty(), "cannot resume from ", path, ": it was written for other data or options:",
              diff.str());
  // Everything is read and checked before the model, the optimiser or the generator changes.
  CheckpointMeta meta;
  meta.fingerprint = stored;
  meta.epoch = read_tensor(archive, path, "epoch", torch::kInt64, 0).item<int64_t>();
  if (meta.epoch < 0) refuse(path, "'epoch' is negative");
  meta.seconds = read_scalar(archive, path, "seconds");
  meta.basis_lr = read_scalar(archive, path, "basis_lr");
  meta.loss_history = read_history(archive, path, "loss_history", meta.epoch);
  meta.seconds_history = read_history(archive, path, "seconds_history", meta.epoch);
  auto rng = read_tensor(archive, path, "rng", torch::kUInt8, 1);
  if (rng.numel() != generator.get_state().numel())
    refuse(path, "'rng' holds " + std::to_string(rng.numel()) + " bytes, not a generator state of " +
                     std::to_string(generator.get_state().numel()));
  torch::Tensor order;
  if (archive.try_read("cursor_order", order)) {
    meta.cursor.order = order;
    meta.cursor.next = read_tensor(archive, path, "cursor_next", torch::kInt64, 0).item<int64_t>();
    meta.cursor.sse = read_scalar(archive, path, "cursor_sse");
    meta.cursor.values = read_tensor(archive, path, "cursor_values", torch::kInt64, 0).item<int64_t>();
    if (order.scalar_type() != torch::kInt64 || order.dim() != 1 || meta.cursor.next < 0 ||
        meta.cursor.next > order.numel() || meta.cursor.values < 0)
      refuse(path, "its part-way epoch (cursor_*) is inconsistent");
    // A permutation of 0 .. n_p - 1 (the number of points is the fingerprint's; the trainer checks it).
    if (order.numel() > 0 && !std::get<0>(order.sort()).equal(torch::arange(order.numel(), torch::kInt64)))
      refuse(path, "its part-way epoch's order is not a permutation of the points");
  }
  auto model_section = read_archive(archive, path, "model");
  auto optim_section = read_archive(archive, path, "optimiser");
  const auto rng_before = generator.get_state();
  const std::string model_backup = bytes_of([&](auto& a) { model->save(a); });
  try {
    generator.set_state(rng);
  } catch (const c10::Error& e) {
    refuse(path, std::string("'rng' is not a generator state (") + e.what_without_backtrace() + ")");
  }
  try {
    load_model_section(model_section, path, model);
  } catch (...) {
    generator.set_state(rng_before);
    throw;
  }
  try {
    load_optimiser_section(optim_section, path, optimiser);
  } catch (...) {
    generator.set_state(rng_before);
    auto a = archive_of(model_backup);
    model->load(a);
    throw;
  }
  return meta;
}

void load_model_state(const std::string& path, Den& model) {
  auto archive = open_archive(path);
  auto section = read_archive(archive, path, "model");
  load_model_section(section, path, model);
}

}  // namespace den
