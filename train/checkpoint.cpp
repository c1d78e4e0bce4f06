#include <den/train/checkpoint.h>

#include <fcntl.h>
#include <unistd.h>

#include <cstdio>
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

std::vector<double> to_vector(const torch::Tensor& t) {
  auto c = t.to(torch::kFloat64).contiguous();
  return std::vector<double>(c.data_ptr<double>(), c.data_ptr<double>() + c.numel());
}
}  // namespace

std::string hash_tensors(const std::vector<torch::Tensor>& tensors) {
  uint64_t h = 1469598103934665603ull;
  auto mix = [&](const void* data, size_t n) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (size_t i = 0; i < n; ++i) {
      h ^= p[i];
      h *= 1099511628211ull;
    }
  };
  for (const auto& t : tensors) {
    if (!t.defined()) {
      mix("undef", 5);
      continue;
    }
    auto c = t.contiguous();
    for (int64_t s : c.sizes()) mix(&s, sizeof s);
    const auto type = static_cast<int>(c.scalar_type());
    mix(&type, sizeof type);
    mix(c.data_ptr(), c.numel() * c.element_size());
  }
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

void save_checkpoint(const std::string& path, Den& model, torch::optim::Optimizer& optimiser,
                     const at::Generator& generator, const CheckpointMeta& meta) {
  torch::serialize::OutputArchive archive;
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
  const std::string tmp = path + ".tmp";
  archive.save_to(tmp);
  {  // on disk before the rename makes it the checkpoint, so a power cut cannot leave an empty file behind
    const int fd = ::open(tmp.c_str(), O_RDONLY);
    TORCH_CHECK(fd >= 0, "checkpoint: cannot reopen ", tmp, " to sync it");
    ::fsync(fd);
    ::close(fd);
  }
  TORCH_CHECK(std::rename(tmp.c_str(), path.c_str()) == 0, "checkpoint: cannot rename ", tmp, " to ", path);
}

CheckpointMeta load_checkpoint(const std::string& path, Den& model, torch::optim::Optimizer& optimiser,
                               at::Generator& generator, const Fingerprint& expected) {
  TORCH_CHECK(std::ifstream(path).good(), "checkpoint ", path, " does not exist or cannot be read");
  torch::serialize::InputArchive archive;
  try {
    archive.load_from(path);
  } catch (const c10::Error& e) {
    TORCH_CHECK(false, "checkpoint ", path, " is not a readable den checkpoint: ", e.what_without_backtrace());
  }
  c10::IValue fp;
  archive.read("fingerprint", fp);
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
  torch::serialize::InputArchive model_archive, optim_archive;
  archive.read("model", model_archive);
  archive.read("optimiser", optim_archive);
  torch::Tensor rng, epoch, seconds, loss_history, seconds_history, basis_lr;
  archive.read("rng", rng);
  archive.read("basis_lr", basis_lr);
  archive.read("epoch", epoch);
  archive.read("seconds", seconds);
  archive.read("loss_history", loss_history);
  archive.read("seconds_history", seconds_history);
  model->load(model_archive);
  optimiser.load(optim_archive);
  generator.set_state(rng);
  CheckpointMeta meta;
  meta.epoch = epoch.item<int64_t>();
  meta.seconds = seconds.item<double>();
  meta.basis_lr = basis_lr.item<double>();
  meta.loss_history = to_vector(loss_history);
  meta.seconds_history = to_vector(seconds_history);
  meta.fingerprint = stored;
  return meta;
}

void load_model_state(const std::string& path, Den& model) {
  TORCH_CHECK(std::ifstream(path).good(), "checkpoint ", path, " does not exist or cannot be read");
  torch::serialize::InputArchive archive, model_archive;
  try {
    archive.load_from(path);
    archive.read("model", model_archive);
    model->load(model_archive);
  } catch (const c10::Error& e) {
    TORCH_CHECK(false, "checkpoint ", path, " does not hold a model of these options: ", e.what_without_backtrace());
  }
}

}  // namespace den
