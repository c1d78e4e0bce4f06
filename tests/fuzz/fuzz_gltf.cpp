// glTF 2.0 meshes, .gltf (JSON) and .glb (binary) (den/scene/mesh.h), and den export's .glb read back
// (den/export/gltf_writer.h). The extension follows the bytes: glb's magic "glTF" or else JSON.
#include "fuzz_support.h"

#include <den/export/gltf_writer.h>
#include <den/scene/mesh.h>

#include <cstdlib>
#include <cstring>

// The seeds' buffers and textures (../shared/data/gltf/*/: Box0.bin, DuckCM.png, ...) are linked beside the
// input, read in place, so that a seed .gltf resolves its external files as it does in its own folder.
// DEN_FUZZ_SHARED names ../shared (tests/fuzz/run.sh sets it).
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  const char* shared = std::getenv("DEN_FUZZ_SHARED");
  if (shared == nullptr) return 0;
  std::error_code ec;
  for (const auto& model : std::filesystem::directory_iterator(std::filesystem::path(shared) / "data/gltf", ec))
    for (const auto& file : std::filesystem::directory_iterator(model.path(), ec)) {
      const auto ext = file.path().extension();
      if (ext != ".gltf" && ext != ".glb")
        std::filesystem::create_symlink(file.path(), den::fuzz::scratch() / file.path().filename(), ec);
    }
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const bool binary = size >= 4 && std::memcmp(data, "glTF", 4) == 0;
  const auto path = den::fuzz::scratch() / (binary ? "input.glb" : "input.gltf");
  den::fuzz::write_bytes(path, data, size);
  den::fuzz::expect_clean(path, [&] { den::load_gltf(path.string()); });
  if (binary) den::fuzz::expect_clean(path, [&] { den::read_den_glb(path.string()); });
  return 0;
}
