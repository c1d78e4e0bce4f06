#include <den/io/exr.h>

#include <den/io/files.h>
#include <den/util/checks.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>

#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfInputFile.h>
#include <OpenEXR/ImfOutputFile.h>

#include <exception>
#include <set>

namespace den {
namespace {

Imf::Compression to_imf(ExrCompression c) {
  switch (c) {
    case ExrCompression::None: return Imf::NO_COMPRESSION;
    case ExrCompression::Piz: return Imf::PIZ_COMPRESSION;
    default: return Imf::ZIP_COMPRESSION;
  }
}

/// The bytes OpenEXR 3.1 reads for a value of `type` at `pos` (within `size`, the stated size), or -1 for the
/// types whose reader takes the stated size (string, stringvector, floatvector, idmanifest, unknown types).
int64_t exr_value_size(const std::string& type, const std::string& bytes, size_t pos, size_t size) {
  static const std::map<std::string, int64_t> fixed = {
      {"box2i", 16},  {"box2f", 16},   {"chromaticities", 32}, {"compression", 1}, {"double", 8},
      {"envmap", 1},  {"float", 4},    {"int", 4},             {"keycode", 28},    {"lineOrder", 1},
      {"m33f", 36},   {"m33d", 72},    {"m44f", 64},           {"m44d", 128},      {"rational", 8},
      {"tiledesc", 9}, {"timecode", 8}, {"v2i", 8},            {"v2f", 8},         {"v2d", 16},
      {"v3i", 12},    {"v3f", 12},     {"v3d", 24},            {"deepImageState", 1}};
  if (auto it = fixed.find(type); it != fixed.end()) return it->second;
  if (type == "chlist") {  // entries (name NUL, 16 bytes) up to an empty name
    size_t p = pos;
    while (p < pos + size && bytes[p] != '\0') {
      const size_t end = bytes.find('\0', p);
      if (end == std::string::npos || end >= pos + size) return static_cast<int64_t>(size) + 1;  // runs past
      p = end + 1 + 16;
    }
    return static_cast<int64_t>(p + 1 - pos);
  }
  if (type == "preview") {  // uint32 width, height, then 4 bytes per pixel
    if (size < 8) return 8;
    uint32_t w = 0, h = 0;
    std::memcpy(&w, bytes.data() + pos, 4);
    std::memcpy(&h, bytes.data() + pos + 4, 4);
    return 8 + 4 * static_cast<int64_t>(w) * static_cast<int64_t>(h);
  }
  return -1;
}

/// The header's attribute list, walked before OpenEXR reads it: OpenEXR allocates each attribute's value at
/// the size the file states, so a corrupt 1 KB file could ask for gigabytes (tests/fuzz/fuzz_exr feeds such files).
/// Every stated size must fit in what is left of the file. Layout (OpenEXR's file-layout document): magic
/// 76 2f 31 01, a 4-byte version with flags (0x400 long names, 0x1000 multi-part), then per part a list of
/// attributes (name NUL, type NUL, int32 size, value), a NUL ending each list and, multi-part, one more NUL.
void check_exr_header(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  auto fail = [&](const std::string& why) {
    TORCH_CHECK(false, path, ": cannot read the EXR: not a valid OpenEXR file: ", why);
  };
  const unsigned char magic[4] = {0x76, 0x2f, 0x31, 0x01};
  if (bytes.size() < 8 || std::memcmp(bytes.data(), magic, 4) != 0) fail("it does not start with EXR's magic number");
  uint32_t version = 0;
  std::memcpy(&version, bytes.data() + 4, 4);
  const size_t max_name = (version & 0x400) ? 255 : 31;
  const bool multipart = (version & 0x1000) != 0;
  size_t pos = 8;
  auto read_name = [&](const char* what) {
    const size_t end = bytes.find('\0', pos);
    if (end == std::string::npos) fail(std::string("the header ends inside ") + what);
    if (end - pos > max_name) fail(std::string(what) + " longer than " + std::to_string(max_name) + " characters");
    std::string name = bytes.substr(pos, end - pos);
    pos = end + 1;
    return name;
  };
  for (int part = 0; part < 65536; ++part) {
    while (true) {
      const std::string name = read_name("an attribute's name");
      if (name.empty()) break;  // the end of this part's header
      const std::string type = read_name("an attribute's type");
      if (bytes.size() - pos < 4) fail("the header ends inside attribute '" + name + "'");
      int32_t size = 0;
      std::memcpy(&size, bytes.data() + pos, 4);
      pos += 4;
      if (size < 0 || static_cast<size_t>(size) > bytes.size() - pos)
        fail("attribute '" + name + "' claims " + std::to_string(size) + " bytes, but " +
             std::to_string(bytes.size() - pos) + " remain in the file");
      // OpenEXR reads a value of a known type by its type, not by the stated size: where the two differ, its
      // reading and this walk would part, and a later size would go unchecked (fuzz_exr feeds such files too).
      const auto value_size = exr_value_size(type, bytes, pos, static_cast<size_t>(size));
      if (value_size >= 0 && value_size != size)
        fail("attribute '" + name + "' of type " + type + " states " + std::to_string(size) +
             " bytes, but its value takes " + std::to_string(value_size));
      pos += static_cast<size_t>(size);
    }
    if (!multipart) return;
    if (pos >= bytes.size()) fail("the multi-part header list is not terminated");
    if (bytes[pos] == '\0') return;  // the empty header that ends the list
  }
  fail("more than 65536 parts");
}

/// The most values read_exr decodes: 2^26 (a 256 MB float tensor) or 2048 per byte of the file, whichever is
/// more (a real image compresses far less than 2048 : 1; a corrupt header asking for more is refused before
/// anything is allocated).
int64_t max_exr_values(const std::string& path) {
  std::error_code ec;
  const auto bytes = static_cast<int64_t>(std::filesystem::file_size(path, ec));
  return std::max<int64_t>(int64_t{1} << 26, ec ? 0 : 2048 * bytes);
}

}  // namespace

void write_exr(const std::string& path, const torch::Tensor& image, const std::vector<std::string>& channel_names,
               const ExrWriteOptions& options) {
  TORCH_CHECK(image.defined() && image.dim() == 3 && image.size(0) >= 1 && image.size(1) >= 1 &&
                  image.size(2) >= 1,
              path, ": the image to write has shape ", shape_string(image), "; expected [H, W, K] with H, W, K >= 1");
  TORCH_CHECK(image.scalar_type() == torch::kFloat32 || image.scalar_type() == torch::kFloat64, path,
              ": the image to write must be float32 or float64, got ", image.scalar_type());
  const int64_t H = image.size(0), W = image.size(1), K = image.size(2);
  TORCH_CHECK(static_cast<int64_t>(channel_names.size()) == K, path, ": ", channel_names.size(),
              " channel names for an image of ", K, " channels; expected one name per channel");
  TORCH_CHECK(H <= 0x7fffffff && W <= 0x7fffffff, path, ": image ", shape_string(image), " is too large for EXR");
  std::set<std::string> seen;
  for (const auto& name : channel_names) {
    TORCH_CHECK(!name.empty(), path, ": a channel name is empty; expected non-empty names");
    TORCH_CHECK(seen.insert(name).second, path, ": channel name '", name, "' appears twice; expected distinct names");
  }
  const auto& types = options.channel_types();
  TORCH_CHECK(types.empty() || static_cast<int64_t>(types.size()) == K, path, ": ExrWriteOptions::channel_types has ",
              types.size(), " entries for ", K, " channels; expected none or one per channel");

  // Interleaved [H, W, K] buffers, one per storage type: an OpenEXR output slice must have its channel's type.
  // torch's Half is IEEE binary16 with round-to-nearest-even, the same bits and rounding as Imath::half.
  auto data32 = image.to(torch::kFloat32).contiguous();
  auto data16 = data32.to(torch::kHalf).contiguous();
  auto* base32 = reinterpret_cast<char*>(data32.data_ptr<float>());
  auto* base16 = reinterpret_cast<char*>(data16.data_ptr<at::Half>());
  const size_t xs32 = sizeof(float) * K, ys32 = xs32 * W, xs16 = sizeof(at::Half) * K, ys16 = xs16 * W;

  const std::string tmp = temporary_path(path);
  try {
    Imf::Header header(static_cast<int>(W), static_cast<int>(H));
    header.compression() = to_imf(options.compression());
    Imf::FrameBuffer fb;
    for (int64_t k = 0; k < K; ++k) {
      const auto t = types.empty() ? options.pixel_type() : types[k];
      if (t == ExrPixelType::Half) {
        header.channels().insert(channel_names[k], Imf::Channel(Imf::HALF));
        fb.insert(channel_names[k], Imf::Slice(Imf::HALF, base16 + k * sizeof(at::Half), xs16, ys16));
      } else {
        header.channels().insert(channel_names[k], Imf::Channel(Imf::FLOAT));
        fb.insert(channel_names[k], Imf::Slice(Imf::FLOAT, base32 + k * sizeof(float), xs32, ys32));
      }
    }
    {
      Imf::OutputFile out(tmp.c_str(), header);
      out.setFrameBuffer(fb);
      out.writePixels(static_cast<int>(H));
    }  // the destructor finishes and closes the file before the rename
  } catch (const std::exception& e) {
    discard_file(tmp);
    TORCH_CHECK(false, path, ": cannot write the EXR: ", e.what());
  }
  commit_file(tmp, path);
}

int64_t ExrImage::channel_index(const std::string& name) const {
  for (size_t i = 0; i < channel_names.size(); ++i)
    if (channel_names[i] == name) return static_cast<int64_t>(i);
  TORCH_CHECK(false, "EXR image has no channel '", name, "'; it holds: ", c10::Join(", ", channel_names));
}

torch::Tensor ExrImage::channel(const std::string& name) const { return pixels.select(2, channel_index(name)); }

bool ExrImage::has_channel(const std::string& name) const {
  return std::find(channel_names.begin(), channel_names.end(), name) != channel_names.end();
}

torch::Tensor ExrImage::rgb(const std::string& where) const {
  if (has_channel("R") && has_channel("G") && has_channel("B"))
    return torch::stack({channel("R"), channel("G"), channel("B")}, 2).contiguous();
  TORCH_CHECK(has_channel("Y"), where, ": no R, G, B (or Y) channels in the EXR file");
  return channel("Y").unsqueeze(2).expand({-1, -1, 3}).contiguous();
}

ExrImage read_exr(const std::string& path) {
  TORCH_CHECK(is_regular_file(path), path, ": cannot read the EXR: no such file");
  check_exr_header(path);
  ExrImage img;
  try {
    Imf::InputFile in(path.c_str());
    const auto dw = in.header().dataWindow();
    const int64_t W = static_cast<int64_t>(dw.max.x) - dw.min.x + 1, H = static_cast<int64_t>(dw.max.y) - dw.min.y + 1;
    TORCH_CHECK(W >= 1 && H >= 1, path, ": empty data window");
    for (auto it = in.header().channels().begin(); it != in.header().channels().end(); ++it) {
      const auto& ch = it.channel();
      TORCH_CHECK(ch.type == Imf::HALF || ch.type == Imf::FLOAT, path, ": channel '", it.name(),
                  "' is stored as uint; expected half or float channels");
      TORCH_CHECK(ch.xSampling == 1 && ch.ySampling == 1, path, ": channel '", it.name(), "' is subsampled (",
                  ch.xSampling, " x ", ch.ySampling, "); expected full-resolution channels");
      img.channel_names.emplace_back(it.name());
      img.channel_types.push_back(ch.type == Imf::HALF ? ExrPixelType::Half : ExrPixelType::Float);
    }
    const int64_t K = static_cast<int64_t>(img.channel_names.size());
    TORCH_CHECK(K >= 1, path, ": the file has no channels");
    const int64_t limit = max_exr_values(path);
    TORCH_CHECK(W <= limit && H <= limit / W && K <= limit / (W * H), path, ": the data window (", W, " x ", H,
                " pixels, ", K, " channels) holds more values than a file of this size can (at most ", limit,
                "): a corrupt header");
    img.pixels = torch::zeros({H, W, K}, torch::kFloat32);
    auto* base = reinterpret_cast<char*>(img.pixels.data_ptr<float>());
    const size_t xs = sizeof(float) * K, ys = xs * W;
    // OpenEXR addresses pixel (x, y) of the data window at origin + x * xs + y * ys. Slice::Make shifts the origin
    // so that the window's corner lands on element 0, in integer arithmetic: a pointer moved that far outside
    // the tensor is undefined behaviour (UBSan flags it under tests/fuzz/fuzz_exr for a data window at x = -2^31).
    Imf::FrameBuffer fb;
    for (int64_t k = 0; k < K; ++k)
      fb.insert(img.channel_names[k], Imf::Slice::Make(Imf::FLOAT, base + k * sizeof(float), dw, xs, ys));
    in.setFrameBuffer(fb);
    in.readPixels(dw.min.y, dw.max.y);
  } catch (const c10::Error&) {
    throw;
  } catch (const std::exception& e) {
    TORCH_CHECK(false, path, ": cannot read the EXR: ", e.what());
  }
  return img;
}

}  // namespace den
