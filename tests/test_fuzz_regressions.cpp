// Inputs from the fuzzers (tests/fuzz) that reach a loader's edge cases, rebuilt by hand (byte for byte what
// matters): each is refused with an error naming the file, before anything large is allocated.
#include "rgl_test_support.h"
#include "test_support.h"

#include <den/io/exr.h>
#include <den/io/rgbe.h>
#include <den/io/tensor_file.h>
#include <den/train/app/run.h>

#include <cstdint>
#include <cstring>
#include <functional>

namespace {

/// An OpenEXR header attribute: name NUL, type NUL, int32 size, value (value may be shorter than `size`).
std::string attribute(const std::string& name, const std::string& type, int32_t size, const std::string& value) {
  std::string a = name + '\0' + type + '\0';
  a.append(reinterpret_cast<const char*>(&size), 4);
  return a + value;
}

std::string int32s(std::initializer_list<int32_t> v) {
  std::string s;
  for (int32_t x : v) s.append(reinterpret_cast<const char*>(&x), 4);
  return s;
}

const std::string kMagicAndVersion = std::string("\x76\x2f\x31\x01\x02\x00\x00\x00", 8);

/// One FLOAT channel "R" (chlist: name NUL, int32 type 2, uint8 pLinear, 3 reserved, int32 x and y sampling; NUL).
std::string channels_r() {
  const std::string list = std::string("R\0", 2) + int32s({2}) + std::string(4, '\0') + int32s({1, 1}) + '\0';
  return attribute("channels", "chlist", static_cast<int32_t>(list.size()), list);
}

void write(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}

/// `read` (den::read_exr unless given) refuses `path` with an error naming it and saying `reason`.
void expect_refused(const std::string& path, const std::string& reason,
                    const std::function<void(const std::string&)>& read = [](const std::string& p) { den::read_exr(p); }) {
  try {
    read(path);
    FAIL() << path << " was read";
  } catch (const c10::Error& e) {
    const std::string msg = e.what_without_backtrace();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_NE(msg.find(reason), std::string::npos) << msg;
  }
}

TEST(FuzzRegression, RgbeSizeLineBeyondTheFileIsRefused) {
  // From fuzz_hdr: a size line of -Y 9223372036854775807 +X 2048, whose 4 H W overflows int64 (UBSan) unless the
  // size is checked against the file first. The same with sizes that do not overflow but that no file this short
  // can hold, and a valid 1 x 1 flat image beside them.
  den::test::TempDir dir;
  const std::string header = "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n";
  for (const std::string size : {"-Y 9223372036854775807 +X 2048", "-Y 3 +X 9223372036854775807", "-Y 100000 +X 100"}) {
    const auto path = dir.file("huge.hdr");
    write(path, header + size + "\n" + std::string(64, '\x80'));
    SCOPED_TRACE(size);
    expect_refused(path, "more than the", [](const std::string& p) { den::read_rgbe(p); });
  }
  const auto ok = dir.file("one.hdr");
  write(ok, header + "-Y 1 +X 1\n" + std::string("\x80\x40\x20\x81", 4));
  const auto img = den::read_rgbe(ok);
  ASSERT_EQ(img.sizes(), (std::vector<int64_t>{1, 1, 3}));
  EXPECT_FLOAT_EQ(img[0][0][0].item<float>(), (128 + 0.5f) * std::ldexp(1.0f, 129 - 136));
}

TEST(FuzzRegression, ExrAttributeClaimingGigabytesIsRefused) {
  // From fuzz_exr: 876 bytes whose "channels" attribute claims 1.8 GB, which OpenEXR allocates unless the
  // header walk refuses it first (libFuzzer: out-of-memory, malloc(1879048192)).
  den::test::TempDir dir;
  const auto path = dir.file("huge_attribute.exr");
  write(path, kMagicAndVersion + attribute("channels", "chlist", 0x70000000, std::string(40, 'x')) + '\0');
  expect_refused(path, "attribute 'channels' claims 1879048192 bytes");
}

TEST(FuzzRegression, ExrDataWindowBeyondTheFileIsRefused) {
  // A well-formed header whose data window holds 10^10 pixels, in an 800 KB file: refused before the 40 GB
  // tensor is allocated.
  den::test::TempDir dir;
  const auto path = dir.file("huge_window.exr");
  const std::string box = int32s({0, 0, 99999, 99999});
  const std::string header = channels_r() + attribute("compression", "compression", 1, std::string(1, '\0')) +
                             attribute("dataWindow", "box2i", 16, box) +
                             attribute("displayWindow", "box2i", 16, box) +
                             attribute("lineOrder", "lineOrder", 1, std::string(1, '\0')) +
                             attribute("pixelAspectRatio", "float", 4, std::string("\x00\x00\x80\x3f", 4)) +
                             attribute("screenWindowCenter", "v2f", 8, std::string(8, '\0')) +
                             attribute("screenWindowWidth", "float", 4, std::string("\x00\x00\x80\x3f", 4)) + '\0';
  write(path, kMagicAndVersion + header + std::string(100000 * 8 + 64, '\0'));  // and a line-offset table
  expect_refused(path, "a corrupt header");
}

TEST(FuzzRegression, ExrAttributeStatingAnotherSizeThanItsTypeIsRefused) {
  // From fuzz_exr: a "compression" attribute stating 292 bytes. OpenEXR reads its 1 byte and goes on 291 bytes
  // early, where an attribute of unknown type claims 2 GB (malloc(2003763712)).
  den::test::TempDir dir;
  const auto path = dir.file("misaligned.exr");
  const std::string inner = attribute("junk", "opaque_type", 0x77000000, "");
  write(path, kMagicAndVersion + channels_r() +
                  attribute("compression", "compression", static_cast<int32_t>(1 + inner.size() + 8),
                            std::string(1, '\0') + inner + std::string(8, 'x')) + '\0');
  expect_refused(path, "attribute 'compression' of type compression states");
}

TEST(FuzzRegression, ExrDataWindowFarFromTheOriginReads) {
  // From fuzz_exr (UBSan): a data window far from (0, 0), which would put a frame-buffer origin computed by
  // pointer arithmetic gigabytes outside the tensor. A 1 x 1 image at (1e9, 1e9), uncompressed: its one value
  // must read back (under UBSan, tests/fuzz, without undefined behaviour).
  den::test::TempDir dir;
  const auto path = dir.file("far.exr");
  const int32_t at = 1000000000;  // OpenEXR refuses windows beyond 2^30
  const std::string window = int32s({at, at, at, at}), display = int32s({0, 0, 0, 0});
  const std::string header = channels_r() + attribute("compression", "compression", 1, std::string(1, '\0')) +
                             attribute("dataWindow", "box2i", 16, window) +
                             attribute("displayWindow", "box2i", 16, display) +
                             attribute("lineOrder", "lineOrder", 1, std::string(1, '\0')) +
                             attribute("pixelAspectRatio", "float", 4, std::string("\x00\x00\x80\x3f", 4)) +
                             attribute("screenWindowCenter", "v2f", 8, std::string(8, '\0')) +
                             attribute("screenWindowWidth", "float", 4, std::string("\x00\x00\x80\x3f", 4)) + '\0';
  const uint64_t chunk = kMagicAndVersion.size() + header.size() + 8;  // after the one-entry offset table
  const float value = 0.625f;
  std::string file = kMagicAndVersion + header;
  file.append(reinterpret_cast<const char*>(&chunk), 8);
  file += int32s({at, 4});
  file.append(reinterpret_cast<const char*>(&value), 4);
  write(path, file);
  const auto image = den::read_exr(path);
  ASSERT_EQ(image.pixels.sizes(), (std::vector<int64_t>{1, 1, 1}));
  EXPECT_EQ(image.pixels.item<float>(), value);
}

TEST(FuzzRegression, ExrHeaderEndingInsideAnAttributeIsRefused) {
  den::test::TempDir dir;
  const auto path = dir.file("cut.exr");
  write(path, kMagicAndVersion + std::string("channels\0chl", 12));
  expect_refused(path, "the header ends inside");
}

TEST(FuzzRegression, TensorFileShapeWithAHugeSizeAfterAZeroIsRefused) {
  // From fuzz_tensor_file: a field of shape [0, 128, 1238481442832388, 2^64 - 3088432267580020726]: the product
  // stays 0 and the last size turns negative as int64, where LibTorch's own error would name no file.
  den::test::TempDir dir;
  const auto path = dir.file("huge_shape.bsdf");
  den::test::write_bytes(path, den::test::encode_tensor_file(
                                   {{"ndf", 10, {0, 128, 1238481442832388ull, 15358311806129530890ull}, {}}}));
  try {
    den::read_tensor_file(path);
    FAIL() << "read";
  } catch (const c10::Error& e) {
    const std::string msg = e.what_without_backtrace();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_NE(msg.find("shape is larger than the file"), std::string::npos) << msg;
  }
}

TEST(FuzzRegression, ModelJsonWhoseCaptureDoesNotMatchIsNamed) {
  // From fuzz_saved_model: model.json's "channels" changed (3 to 1), which the capture's check alone would
  // report without naming model.json...
  den::test::TempDir dir;
  const auto out = dir.path / "fit";
  den::run_fit(den::RunOptions().out(out.string()).n_c(2).progress(false).trainer(
      den::TrainerOptions().epochs(1).seconds(0)));
  auto model = nlohmann::json::parse(std::ifstream(out / "model.json"));
  const auto original = model;
  // ... and its "n_c" set to 0, which DistanceMeasure's own check would report, naming no file.
  for (const auto& [field, value] : std::vector<std::pair<std::string, int>>{{"channels", 1}, {"n_c", 0}}) {
    model = original;
    model[field] = value;
    std::ofstream(out / "model.json") << model.dump();
    try {
      den::load_saved_model(out.string());
      FAIL() << "loaded with " << field << " " << value;
    } catch (const c10::Error& e) {
      const std::string msg = e.what_without_backtrace();
      EXPECT_NE(msg.find((out / "model.json").string()), std::string::npos) << msg;
      EXPECT_NE(msg.find(field), std::string::npos) << msg;
    }
  }
}

TEST(FuzzRegression, ModelJsonThatTheCheckpointDoesNotMatchIsNamed) {
  // From fuzz_saved_model: model.json's n_s changed (90 to 91). The checkpoint's refusal names both files, since
  // model.json may be the one that is wrong, not checkpoint.pt.
  den::test::TempDir dir;
  const auto out = dir.path / "fit";
  den::run_fit(den::RunOptions().out(out.string()).n_c(2).progress(false).trainer(
      den::TrainerOptions().epochs(1).seconds(0)));
  auto model = nlohmann::json::parse(std::ifstream(out / "model.json"));
  model["n_s"] = model.at("n_s").get<int64_t>() + 1;
  std::ofstream(out / "model.json") << model.dump();
  try {
    den::load_saved_model(out.string());
    FAIL() << "loaded";
  } catch (const c10::Error& e) {
    const std::string msg = e.what_without_backtrace();
    EXPECT_NE(msg.find((out / "model.json").string()), std::string::npos) << msg;
    EXPECT_NE(msg.find((out / "checkpoint.pt").string()), std::string::npos) << msg;
  }
}

}  // namespace
