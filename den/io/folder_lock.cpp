#include <den/io/folder_lock.h>

#include <c10/util/Exception.h>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <map>
#include <mutex>

namespace den {

namespace {
std::mutex registry_mutex;
}  // namespace

struct FolderLock::Held {
  std::string folder;
  std::string key;
  int fd = -1;
  ~Held();
  /// The folders this process holds, by canonical path (guarded by registry_mutex).
  static std::map<std::string, std::weak_ptr<Held>>& registry() {
    static std::map<std::string, std::weak_ptr<Held>> held;
    return held;
  }
};

FolderLock::Held::~Held() {
  std::lock_guard<std::mutex> guard(registry_mutex);
  registry().erase(key);
  if (fd >= 0) ::close(fd);  // closing the only descriptor releases the flock
}

FolderLock FolderLock::acquire(const std::string& folder, const std::string& who) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(folder, ec);
  TORCH_CHECK(!ec, who, ": cannot create the output folder ", folder, ": ", ec.message());
  const std::string key = fs::weakly_canonical(folder, ec).string();
  std::lock_guard<std::mutex> guard(registry_mutex);
  FolderLock lock;
  auto& registry = Held::registry();
  if (auto it = registry.find(key); it != registry.end()) {
    if ((lock.held_ = it->second.lock())) return lock;  // this process holds it already
  }
  const std::string path = (fs::path(folder) / ".den.lock").string();
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  TORCH_CHECK(fd >= 0, who, ": cannot create the lock file ", path, ": ", std::strerror(errno));
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int error = errno;
    char pid[32] = {0};
    const ssize_t n = ::pread(fd, pid, sizeof pid - 1, 0);
    ::close(fd);
    const std::string owner = n > 0 ? std::string(pid, static_cast<size_t>(n)) : std::string("unknown");
    TORCH_CHECK(error != EWOULDBLOCK, who, ": the output folder ", folder,
                " is in use by another den process (pid ", owner, ", holding ", path,
                "); two runs on one folder would overwrite each other's checkpoint and outputs: wait for it to "
                "finish or choose another output folder. Nothing was written.");
    TORCH_CHECK(false, who, ": cannot lock ", path, ": ", std::strerror(error));
  }
  const std::string pid = std::to_string(::getpid());
  if (::ftruncate(fd, 0) != 0 || ::pwrite(fd, pid.data(), pid.size(), 0) != static_cast<ssize_t>(pid.size())) {
    // the lock holds without the id; only the other process's message would lack it
  }
  lock.held_ = std::make_shared<Held>();
  lock.held_->folder = folder;
  lock.held_->key = key;
  lock.held_->fd = fd;
  registry[key] = lock.held_;
  return lock;
}

const std::string& FolderLock::folder() const {
  static const std::string none;
  return held_ ? held_->folder : none;
}

}  // namespace den
