#include <den/io/png.h>

#include <den/io/files.h>
#include <den/util/checks.h>

#include <png.h>

#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <memory>
#include <vector>

// libpng reports errors through a callback that must not return; it longjmps back to the setjmp in the
// function that called libpng. A longjmp skips C++ destructors, so the functions holding a setjmp below keep
// only trivially destructible locals and leave every owning object (buffers, the FILE) to their callers.

namespace den {
namespace {

constexpr size_t kMessageSize = 512;

struct PngError {
  char message[kMessageSize] = {0};
};

void on_png_error(png_structp png, png_const_charp message) {
  auto* err = static_cast<PngError*>(png_get_error_ptr(png));
  if (err != nullptr) std::snprintf(err->message, kMessageSize, "%s", message != nullptr ? message : "unknown");
  png_longjmp(png, 1);
}

// Warnings (an unknown chunk, a bad CRC in an ancillary chunk) do not stop the read and are not printed:
// libpng's default prints them on stderr, which would clutter every loader that reads a hundred images.
void on_png_warning(png_structp, png_const_charp) {}

struct FileCloser {
  void operator()(std::FILE* f) const {
    if (f != nullptr) std::fclose(f);
  }
};
using FilePtr = std::unique_ptr<std::FILE, FileCloser>;

FilePtr open_for_reading(const std::string& path) {
  TORCH_CHECK(is_regular_file(path), path, ": cannot read the PNG: no such file");
  FilePtr f(std::fopen(path.c_str(), "rb"));
  TORCH_CHECK(f != nullptr, path, ": cannot open the PNG for reading: ", std::strerror(errno));
  unsigned char sig[8] = {0};
  const size_t got = std::fread(sig, 1, sizeof(sig), f.get());
  TORCH_CHECK(got == sizeof(sig) && png_sig_cmp(sig, 0, sizeof(sig)) == 0, path,
              ": not a PNG file (the 8-byte PNG signature is missing)");
  return f;
}

// The decoded layout, filled by decode() before it reads any pixel.
struct Decoded {
  PngInfo info;
  size_t row_bytes = 0;
  std::vector<unsigned char> data;     // height * row_bytes
  std::vector<png_bytep> rows;         // pointers into data
};

// Set up the expansions and read the header. The stream is positioned after the signature.
void setup_transforms(png_structp png, png_infop info_ptr, PngInfo* info) {
  png_set_sig_bytes(png, 8);
  png_read_info(png, info_ptr);
  const int depth = png_get_bit_depth(png, info_ptr);
  const int color = png_get_color_type(png, info_ptr);
  if (color == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
  if (color == PNG_COLOR_TYPE_GRAY && depth < 8) png_set_expand_gray_1_2_4_to_8(png);
  if (png_get_valid(png, info_ptr, PNG_INFO_tRNS)) png_set_tRNS_to_alpha(png);
  // PNG stores 16-bit samples big-endian; swap so they read as native uint16 on a little-endian host.
  const uint16_t probe = 1;
  unsigned char first = 0;
  std::memcpy(&first, &probe, 1);
  if (depth == 16 && first == 1) png_set_swap(png);
  png_set_interlace_handling(png);
  png_read_update_info(png, info_ptr);
  info->height = png_get_image_height(png, info_ptr);
  info->width = png_get_image_width(png, info_ptr);
  info->channels = png_get_channels(png, info_ptr);
  info->bit_depth = depth == 16 ? 16 : 8;
}

// Returns false with err filled on a libpng error. `out` is owned by the caller (see the note at the top).
bool decode(std::FILE* f, bool header_only, Decoded* out, PngError* err) {
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, err, on_png_error, on_png_warning);
  if (png == nullptr) {
    std::snprintf(err->message, kMessageSize, "out of memory creating the PNG reader");
    return false;
  }
  png_infop info_ptr = png_create_info_struct(png);
  if (info_ptr == nullptr) {
    png_destroy_read_struct(&png, nullptr, nullptr);
    std::snprintf(err->message, kMessageSize, "out of memory creating the PNG reader");
    return false;
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_read_struct(&png, &info_ptr, nullptr);
    return false;
  }
  png_init_io(png, f);
  setup_transforms(png, info_ptr, &out->info);
  if (!header_only) {
    out->row_bytes = png_get_rowbytes(png, info_ptr);
    // resize may throw bad_alloc: that unwinds normally (no longjmp involved), leaking only the reader.
    out->data.resize(out->row_bytes * static_cast<size_t>(out->info.height));
    out->rows.resize(static_cast<size_t>(out->info.height));
    for (int64_t r = 0; r < out->info.height; ++r) out->rows[r] = out->data.data() + r * out->row_bytes;
    png_read_image(png, out->rows.data());
    png_read_end(png, nullptr);
  }
  png_destroy_read_struct(&png, &info_ptr, nullptr);
  return true;
}

template <typename Sample, typename Scalar>
void convert(const Decoded& d, Scalar* dst) {
  const int64_t n = d.info.width * d.info.channels;
  const Scalar scale = Scalar(1) / static_cast<Scalar>(d.info.bit_depth == 16 ? 65535 : 255);
  for (int64_t r = 0; r < d.info.height; ++r) {
    const auto* src = reinterpret_cast<const Sample*>(d.rows[r]);
    Scalar* out = dst + r * n;
    for (int64_t i = 0; i < n; ++i) out[i] = static_cast<Scalar>(src[i]) * scale;
  }
}

bool encode(std::FILE* f, const PngInfo& info, png_bytep* rows, int level, PngError* err) {
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, err, on_png_error, on_png_warning);
  if (png == nullptr) {
    std::snprintf(err->message, kMessageSize, "out of memory creating the PNG writer");
    return false;
  }
  png_infop info_ptr = png_create_info_struct(png);
  if (info_ptr == nullptr) {
    png_destroy_write_struct(&png, nullptr);
    std::snprintf(err->message, kMessageSize, "out of memory creating the PNG writer");
    return false;
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info_ptr);
    return false;
  }
  png_init_io(png, f);
  png_set_compression_level(png, level);
  static const int kColor[] = {0, PNG_COLOR_TYPE_GRAY, PNG_COLOR_TYPE_GRAY_ALPHA, PNG_COLOR_TYPE_RGB,
                               PNG_COLOR_TYPE_RGB_ALPHA};
  png_set_IHDR(png, info_ptr, static_cast<png_uint_32>(info.width), static_cast<png_uint_32>(info.height),
               info.bit_depth, kColor[info.channels], PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info_ptr);
  const uint16_t probe = 1;
  unsigned char first = 0;
  std::memcpy(&first, &probe, 1);
  if (info.bit_depth == 16 && first == 1) png_set_swap(png);
  png_write_image(png, rows);
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info_ptr);
  return true;
}

}  // namespace

PngInfo read_png_info(const std::string& path) {
  auto f = open_for_reading(path);
  Decoded d;
  PngError err;
  TORCH_CHECK(decode(f.get(), true, &d, &err), path, ": cannot read the PNG header: ", err.message);
  return d.info;
}

PngImage read_png(const std::string& path, torch::ScalarType dtype) {
  TORCH_CHECK(dtype == torch::kFloat32 || dtype == torch::kFloat64, "read_png(", path,
              "): dtype must be float32 or float64, got ", dtype);
  auto f = open_for_reading(path);
  Decoded d;
  PngError err;
  TORCH_CHECK(decode(f.get(), false, &d, &err), path, ": cannot decode the PNG: ", err.message);
  PngImage img;
  img.bit_depth = d.info.bit_depth;
  img.pixels = torch::empty({d.info.height, d.info.width, d.info.channels}, torch::TensorOptions().dtype(dtype));
  AT_DISPATCH_FLOATING_TYPES(img.pixels.scalar_type(), "read_png", [&] {
    if (d.info.bit_depth == 16)
      convert<uint16_t, scalar_t>(d, img.pixels.data_ptr<scalar_t>());
    else
      convert<uint8_t, scalar_t>(d, img.pixels.data_ptr<scalar_t>());
  });
  return img;
}

void write_png(const std::string& path, const torch::Tensor& image, const PngWriteOptions& options) {
  TORCH_CHECK(options.bit_depth() == 8 || options.bit_depth() == 16, path,
              ": PngWriteOptions::bit_depth must be 8 or 16, got ", options.bit_depth());
  TORCH_CHECK(options.compression_level() >= 0 && options.compression_level() <= 9, path,
              ": PngWriteOptions::compression_level must be in [0, 9], got ", options.compression_level());
  TORCH_CHECK(image.defined() && image.dim() == 3 && image.size(2) >= 1 && image.size(2) <= 4, path,
              ": the image to write has shape ", shape_string(image), "; expected [H, W, C] with C in 1..4");
  TORCH_CHECK(image.size(0) >= 1 && image.size(1) >= 1 && image.size(0) <= 0x7fffffff &&
                  image.size(1) <= 0x7fffffff,
              path, ": the image to write has shape ", shape_string(image), "; expected H, W >= 1");
  check_finite(image, (path + ": the image to write").c_str());
  PngInfo info;
  info.height = image.size(0);
  info.width = image.size(1);
  info.channels = image.size(2);
  info.bit_depth = options.bit_depth();
  const double full = options.bit_depth() == 16 ? 65535.0 : 255.0;
  // Round in float64: k / 65535 in float32 times 65535 could round to k +- 1 otherwise.
  auto q = (image.to(torch::kFloat64).clamp(0.0, 1.0) * full).round().to(torch::kInt32).contiguous();
  const int64_t n = info.height * info.width * info.channels;
  const int bytes = options.bit_depth() / 8;
  std::vector<unsigned char> data(static_cast<size_t>(n) * bytes);
  const int32_t* src = q.data_ptr<int32_t>();
  if (bytes == 2) {
    auto* dst = reinterpret_cast<uint16_t*>(data.data());
    for (int64_t i = 0; i < n; ++i) dst[i] = static_cast<uint16_t>(src[i]);
  } else {
    for (int64_t i = 0; i < n; ++i) data[i] = static_cast<unsigned char>(src[i]);
  }
  std::vector<png_bytep> rows(static_cast<size_t>(info.height));
  const size_t row_bytes = static_cast<size_t>(info.width * info.channels * bytes);
  for (int64_t r = 0; r < info.height; ++r) rows[r] = data.data() + r * row_bytes;

  const std::string tmp = temporary_path(path);
  PngError err;
  bool ok = false;
  {
    FilePtr f(std::fopen(tmp.c_str(), "wb"));
    TORCH_CHECK(f != nullptr, path, ": cannot open ", tmp, " for writing: ", std::strerror(errno));
    ok = encode(f.get(), info, rows.data(), options.compression_level(), &err);
    if (ok) ok = std::fflush(f.get()) == 0 && std::ferror(f.get()) == 0;
    if (ok && std::fclose(f.release()) != 0) ok = false;
    if (!ok && err.message[0] == '\0') std::snprintf(err.message, kMessageSize, "%s", std::strerror(errno));
  }
  if (!ok) {
    discard_file(tmp);
    TORCH_CHECK(false, path, ": cannot write the PNG: ", err.message);
  }
  commit_file(tmp, path);
}

}  // namespace den
