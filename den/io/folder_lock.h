#pragma once
// An exclusive claim on an output folder: two den fits on one --out would overwrite each other's checkpoint and
// outputs (both would race on checkpoint.pt.tmp, and one could die part-way). The claim is an advisory lock
// (flock) on FOLDER/.den.lock, which holds the owner's process id for the message; the kernel releases it when
// the process ends however it ends (SIGKILL included), so a crashed run never leaves the folder claimed.
#include <memory>
#include <string>

namespace den {

class FolderLock {
 public:
  /// Create `folder` if needed and claim it for this process. Claims by one process nest (the n_c sweep's runs
  /// inside the sweep's own claim): the folder stays claimed until the last FolderLock on it is gone. Throws
  /// c10::Error when another process holds it, naming the folder, that process's id and what to do; `who` names
  /// the caller in the message ("den fit").
  static FolderLock acquire(const std::string& folder, const std::string& who);

  FolderLock() = default;
  const std::string& folder() const;

 private:
  struct Held;
  std::shared_ptr<Held> held_;
};

}  // namespace den
