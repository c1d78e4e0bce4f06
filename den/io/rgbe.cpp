#include <den/io/rgbe.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <sstream>
#include <vector>

namespace den {
namespace {

/// One scanline of W pixels (4 bytes each) from data[pos...]; advances pos. Throws with `where` on bad data.
void read_scanline(const std::vector<uint8_t>& data, size_t& pos, int64_t W, uint8_t* out, const std::string& where) {
  auto need = [&](size_t n) {
    TORCH_CHECK(pos + n <= data.size(), where, ": the pixel data is truncated");
  };
  need(4);
  const bool rle = W >= 8 && W < 32768 && data[pos] == 2 && data[pos + 1] == 2 && (data[pos + 2] & 0x80) == 0;
  if (!rle) {  // flat pixels (old-style run-length repeats are not written by current tools and are refused)
    need(4 * static_cast<size_t>(W));
    std::copy(data.begin() + pos, data.begin() + pos + 4 * W, out);
    pos += 4 * W;
    return;
  }
  const int64_t width = (static_cast<int64_t>(data[pos + 2]) << 8) | data[pos + 3];
  TORCH_CHECK(width == W, where, ": a run-length scanline says width ", width, ", the header says ", W);
  pos += 4;
  for (int c = 0; c < 4; ++c) {
    int64_t x = 0;
    while (x < W) {
      need(1);
      int count = data[pos++];
      if (count > 128) {  // a run of one value
        count -= 128;
        need(1);
        TORCH_CHECK(x + count <= W, where, ": a run overflows its scanline");
        const uint8_t v = data[pos++];
        for (int k = 0; k < count; ++k) out[4 * (x++) + c] = v;
      } else {  // count literal values
        TORCH_CHECK(count > 0 && x + count <= W, where, ": a literal run is empty or overflows its scanline");
        need(static_cast<size_t>(count));
        for (int k = 0; k < count; ++k) out[4 * (x++) + c] = data[pos++];
      }
    }
  }
}

}  // namespace

torch::Tensor read_rgbe(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  TORCH_CHECK(in.good(), path, ": cannot open the file (missing or unreadable)");
  std::vector<uint8_t> data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  size_t pos = 0;
  auto line = [&]() {
    std::string s;
    while (pos < data.size() && data[pos] != '\n') s.push_back(static_cast<char>(data[pos++]));
    TORCH_CHECK(pos < data.size(), path, ": the header ends before the image size line");
    ++pos;
    return s;
  };
  const std::string magic = line();
  TORCH_CHECK(magic.rfind("#?RADIANCE", 0) == 0 || magic.rfind("#?RGBE", 0) == 0, path,
              ": not a Radiance .hdr file (expected the signature #?RADIANCE or #?RGBE, got '",
              magic.substr(0, 20), "')");
  for (std::string s = line(); !s.empty(); s = line())
    if (s.rfind("FORMAT=", 0) == 0)
      TORCH_CHECK(s == "FORMAT=32-bit_rle_rgbe", path, ": FORMAT: expected 32-bit_rle_rgbe, got '", s.substr(7),
                  "' (XYZE maps are not supported)");
  const std::string size_line = line();
  int64_t H = 0, W = 0;
  char y[3] = {0}, x[3] = {0};
  TORCH_CHECK(std::sscanf(size_line.c_str(), "%2s %ld %2s %ld", y, &H, x, &W) == 4 && std::string(y) == "-Y" &&
                  std::string(x) == "+X" && H > 0 && W > 0,
              path, ": the size line: expected '-Y <height> +X <width>' (the standard orientation), got '",
              size_line, "'");
  // The smallest scanline of W pixels (read_scanline): run-length, 4 header bytes and at least 2 bytes per run of
  // up to 127 values in each of 4 channels; otherwise 4 bytes a pixel. A size the rest of the file cannot hold is
  // refused before anything is allocated (and before 4 H W can overflow, e.g. for a stated size of 2^63 - 1).
  const int64_t left = static_cast<int64_t>(data.size() - pos);
  const int64_t row_min = W >= 8 && W < 32768 ? 4 + 8 * ((W + 126) / 127) : (W <= left / 4 ? 4 * W : left + 1);
  TORCH_CHECK(row_min <= left && H <= left / row_min, path, ": the size line asks for ", H, " x ", W,
              " pixels, more than the ", left, " bytes after it can hold: a corrupt header");
  std::vector<uint8_t> rgbe(static_cast<size_t>(4 * H * W));
  for (int64_t r = 0; r < H; ++r) read_scanline(data, pos, W, rgbe.data() + 4 * r * W, path);
  auto out = torch::empty({H, W, 3}, torch::kFloat32);
  float* o = out.data_ptr<float>();
  for (int64_t i = 0; i < H * W; ++i) {
    const uint8_t* p = rgbe.data() + 4 * i;
    const float scale = p[3] == 0 ? 0.0f : std::ldexp(1.0f, static_cast<int>(p[3]) - 136);  // 2^(e - 128) / 256
    for (int c = 0; c < 3; ++c) o[3 * i + c] = p[3] == 0 ? 0.0f : (p[c] + 0.5f) * scale;
  }
  return out;
}

}  // namespace den
