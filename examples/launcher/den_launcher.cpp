// The `den` command: chooses how OpenMP's threads wait, then runs den-core (the den program) beside it.
//
// OpenMP's threads wait for work by spinning (libgomp: 300,000 spins) unless told otherwise, and beside another
// busy process they take the cores from the threads doing the work. Of the three settings, libgomp's default
// is the fastest alone and by far the slowest beside a busy process, OMP_WAIT_POLICY=PASSIVE the reverse, and
// GOMP_SPINCOUNT=1000 nearly as fast as the default alone and far less slowed by a busy process. den takes the
// last: the speed of an idle machine, and little lost to a busy one (docs/performance.md has the timings).
// libgomp reads the setting once, as it loads, before any main runs, so it is set here, in a process without
// LibTorch, and not in den-core (which would have to run itself again, paying LibTorch's start-up twice). A
// user's own OMP_WAIT_POLICY or GOMP_SPINCOUNT (not empty) is kept.
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include <unistd.h>

namespace {
bool chosen(const char* name) {  // set and not empty
  const char* v = std::getenv(name);
  return v && *v;
}
}  // namespace

int main(int argc, char** argv) {
  (void)argc;
  if (!chosen("OMP_WAIT_POLICY") && !chosen("GOMP_SPINCOUNT")) {
    unsetenv("OMP_WAIT_POLICY");  // (an empty one: libgomp would ignore it anyway)
    setenv("GOMP_SPINCOUNT", "1000", 1);
  }
  char self[4096];
  const ssize_t n = readlink("/proc/self/exe", self, sizeof(self) - 1);
  std::string core = "den-core";
  if (n > 0) {
    self[n] = '\0';
    std::string path(self);
    const auto slash = path.rfind('/');
    core = (slash == std::string::npos ? std::string(".") : path.substr(0, slash)) + "/den-core";
  }
  execv(core.c_str(), argv);
  std::fprintf(stderr, "den: cannot run %s: %s\n", core.c_str(), std::strerror(errno));
  return 127;
}
