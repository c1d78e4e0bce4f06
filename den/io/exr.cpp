#include <den/io/exr.h>

#include <den/io/files.h>
#include <den/util/checks.h>

#include <algorithm>

#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfInputFile.h>
#include <OpenEXR/ImfOutputFile.h>

#include <exception>
#include <set>
#include <sstream>

namespace den {
namespace {

Imf::Compression to_imf(ExrCompression c) {
  switch (c) {
    case ExrCompression::None: return Imf::NO_COMPRESSION;
    case ExrCompression::Piz: return Imf::PIZ_COMPRESSION;
    default: return Imf::ZIP_COMPRESSION;
  }
}

std::string join(const std::vector<std::string>& names) {
  std::ostringstream os;
  for (size_t i = 0; i < names.size(); ++i) os << (i ? ", " : "") << names[i];
  return os.str();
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
  TORCH_CHECK(false, "EXR image has no channel '", name, "'; it holds: ", join(channel_names));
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
    img.pixels = torch::zeros({H, W, K}, torch::kFloat32);
    auto* base = reinterpret_cast<char*>(img.pixels.data_ptr<float>());
    const size_t xs = sizeof(float) * K, ys = xs * W;
    // OpenEXR addresses pixel (x, y) of the data window at base + x * xs + y * ys: shift the origin so that
    // the window's corner lands on element 0.
    char* origin = base - static_cast<ptrdiff_t>(dw.min.x) * static_cast<ptrdiff_t>(xs) -
                   static_cast<ptrdiff_t>(dw.min.y) * static_cast<ptrdiff_t>(ys);
    Imf::FrameBuffer fb;
    for (int64_t k = 0; k < K; ++k)
      fb.insert(img.channel_names[k], Imf::Slice(Imf::FLOAT, origin + k * sizeof(float), xs, ys));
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
