#include <train/capture.h>

#include <den/data/diligent.h>
#include <den/data/synthetic.h>

#include <algorithm>

namespace den {

Capture load_capture(const std::string& data, const CaptureOptions& options) {
  Capture c;
  if (data.empty()) {
    auto s = make_synthetic_capture(SyntheticOptions().n_c(3).seed(options.seed()).brdf(options.brdf()));
    c.name = "synthetic";
    c.source = "built-in synthetic sphere (3 materials, 40 directional lights)";
    c.obs = s.obs;
    c.brdf = s.brdf;
    c.f0 = s.f0[0].item<double>();
    c.height = s.height;
    c.width = s.width;
    c.pixel_index = s.pixel_index;
    c.B_true = s.B_true;
    c.z_true = s.z_true;
    for (int64_t j = 0; j < s.obs.m(); ++j) c.image_names.push_back("light" + std::to_string(j));
    return c;
  }
  auto d = load_diligent(data, DiligentOptions().drop_first(options.drop_first()).brdf(options.brdf()));
  c.name = d.name;
  c.source = data;
  c.obs = d.obs;
  c.brdf = d.brdf;
  c.height = d.height;
  c.width = d.width;
  c.pixel_index = d.pixel_index;
  c.image_names = d.image_names;
  c.bit_depth = d.bit_depth;
  return c;
}

std::vector<int64_t> held_out_images(int64_t m, int64_t stride) {
  std::vector<int64_t> out;
  if (stride <= 0) return out;
  for (int64_t j = 0; j < m; ++j)
    if (j % stride == stride - 1) out.push_back(j);
  return out;
}

std::vector<int64_t> other_images(int64_t m, const std::vector<int64_t>& images) {
  std::vector<int64_t> out;
  for (int64_t j = 0; j < m; ++j)
    if (std::find(images.begin(), images.end(), j) == images.end()) out.push_back(j);
  return out;
}

Observations select_images(const Observations& obs, const std::vector<int64_t>& images) {
  auto idx = torch::tensor(images, torch::kInt64);
  auto L = obs.L.dim() == 3 && obs.L.size(1) == obs.m() ? obs.L.index_select(1, idx) : obs.L;
  return {obs.I.index_select(1, idx).contiguous(), obs.P.index_select(1, idx).contiguous(), L.contiguous(),
          obs.M.index_select(1, idx).contiguous()};
}

}  // namespace den
