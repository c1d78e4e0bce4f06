#pragma once
// The viewer's node tools (examples/viewer) from tests: where they are, whether they can run, and running them.
#include <den/io/png.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include <chrono>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <sys/wait.h>

namespace {
namespace viewer_fs = std::filesystem;

// examples/viewer of this source tree (DEN_VIEWER_DIR overrides): found from this file's path.
std::string viewer_dir() {
  if (const char* env = std::getenv("DEN_VIEWER_DIR")) return env;
  return (viewer_fs::path(__FILE__).parent_path().parent_path() / "examples" / "viewer").string();
}

bool have_command(const std::string& name) {
  return std::system(("command -v " + name + " > /dev/null 2>&1").c_str()) == 0;
}

std::string chromium_command() {
  if (const char* env = std::getenv("CHROMIUM")) return env;
  return "chromium";
}

// Why the browser tools cannot run here ("" when they can). `browser`: chromium is needed too.
std::string missing_tools(bool browser) {
  if (!have_command("node")) return "node is not installed (apt-get install nodejs npm, or scripts/setup.sh)";
  const std::string dir = viewer_dir();
  if (!viewer_fs::exists(viewer_fs::path(dir) / "node_modules" / "three") || !viewer_fs::exists(viewer_fs::path(dir) / "node_modules" / "gltf-validator"))
    return "the viewer's node modules are missing: run npm ci --prefix " + dir + " (or scripts/setup.sh)";
  if (browser && !have_command(chromium_command()))
    return "chromium is not installed (apt-get install chromium, or scripts/setup.sh; CHROMIUM= names another)";
  return "";
}

struct RunResult {
  int status = -1;
  std::string out;
};

// Run a shell command; stdout is returned, stderr goes to the test log.
RunResult run(const std::string& command) {
  RunResult r;
  FILE* p = ::popen(command.c_str(), "r");
  if (p == nullptr) return r;
  std::array<char, 4096> buf{};
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  const int status = ::pclose(p);
  r.status = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

std::string quoted(const std::string& s) { return "'" + s + "'"; }

// gltf-validator's summary of `file` (validate.mjs's first line: numErrors, numWarnings, ...); `status` its exit.
inline nlohmann::json validate_glb(const std::string& file, int* status = nullptr) {
  const auto r = run("node " + quoted(viewer_dir() + "/validate.mjs") + " " + quoted(file) + " 2>/dev/null");
  if (status) *status = r.status;
  std::printf("  gltf-validator: %s", r.out.substr(0, r.out.find('\n') + 1).c_str());
  try {
    return nlohmann::json::parse(r.out.substr(0, r.out.find('\n')));
  } catch (const std::exception&) {
    return nlohmann::json();
  }
}

// A screenshot of `glb` seen by den's pinhole camera in `camera_file` (scene.json's form), from the viewer page
// in headless Chromium: RGB [H, W, 3] and the object's pixels (alpha > 0.5).
struct Shot {
  torch::Tensor rgb;    // [H, W, 3] float32 display values in [0, 1]
  torch::Tensor mask;   // [H, W] bool, alpha > 0.5
  double seconds = 0;
};

Shot screenshot(const std::string& glb, const std::string& camera_file, const std::string& out, const std::string& lighting) {
  const auto start = std::chrono::steady_clock::now();
  const auto r = run("node " + quoted(viewer_dir() + "/screenshot.mjs") + " --model " + quoted(glb) + " --camera " +
                     quoted(camera_file) + " --out " + quoted(out) + " --lighting " + lighting + " --chromium " +
                     quoted(chromium_command()));
  EXPECT_EQ(r.status, 0) << "screenshot.mjs failed: " << r.out;
  Shot s;
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (r.status != 0) return s;
  auto px = den::read_png(out).pixels;
  EXPECT_EQ(px.size(2), 4) << "expected an RGBA screenshot";
  s.rgb = px.narrow(2, 0, 3);
  s.mask = px.select(2, 3) > 0.5;
  return s;
}

double iou(const torch::Tensor& a, const torch::Tensor& b) {
  return (a & b).sum().item<double>() / std::max(1.0, (a | b).sum().item<double>());
}

}  // namespace
