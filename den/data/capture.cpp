#include <den/data/capture.h>

#include <den/data/geometry.h>

#include <ATen/CPUGeneratorImpl.h>

#include <algorithm>
#include <cmath>

namespace den {

Capture perturb_normals(const Capture& capture, double amplitude_deg, uint64_t seed) {
  TORCH_CHECK(capture.normals.defined() && capture.light_dirs.defined() && !capture.brdf.colocated(),
              "perturb_normals: ", capture.source, " has no normals and light directions of a directional rig");
  TORCH_CHECK(amplitude_deg >= 0 && amplitude_deg < 90, "perturb_normals: amplitude must be in [0, 90) degrees, got ",
              amplitude_deg);
  Capture c = capture;
  auto n = capture.normals.to(torch::kFloat64);
  auto gen = at::detail::createCPUGenerator(seed);
  auto theta = torch::acos(n.select(1, 2).clamp(-1.0, 1.0));
  auto phi = torch::atan2(n.select(1, 1), n.select(1, 0));
  auto delta = (torch::rand({n.size(0)}, gen, torch::dtype(torch::kFloat64)) * 2 - 1) * (amplitude_deg * M_PI / 180.0);
  // Keep the normal facing the camera: a polar angle past 90 degrees would turn the point away from the view.
  auto theta_new = (theta + delta).clamp(0.0, 89.9 * M_PI / 180.0);
  auto n_new = torch::stack({torch::sin(theta_new) * torch::cos(phi), torch::sin(theta_new) * torch::sin(phi),
                             torch::cos(theta_new)}, 1);
  auto wi = capture.light_dirs.to(torch::kFloat64).unsqueeze(0);          // [1, m, 3]
  auto wo = torch::tensor({0.0, 0.0, 1.0}, torch::kFloat64).view({1, 1, 3});
  auto P = cosines_from_directions(n_new.unsqueeze(1), wi, wo);           // [n_p, m, 4]
  auto M = (P.select(2, 0) > kMinDmCosine) & (P.select(2, 1) > 0);
  if (capture.saturated.defined()) M = M & ~capture.saturated;
  c.obs.P = P.to(capture.obs.P.scalar_type()).contiguous();
  c.obs.M = M.contiguous();
  c.normals = n_new.to(capture.normals.scalar_type());
  return c;
}

Capture expand_colocated(const Capture& capture) {
  if (!capture.brdf.colocated()) return capture;
  Capture c = capture;
  auto cos_i = capture.obs.P.select(2, 0);
  c.obs.P = torch::stack({cos_i, cos_i, cos_i, torch::ones_like(cos_i)}, 2).contiguous();
  c.brdf.colocated(false);
  return c;
}

Capture with_dtype(const Capture& capture, torch::ScalarType dtype) {
  Capture c = capture;
  c.obs.I = capture.obs.I.to(dtype);
  c.obs.P = capture.obs.P.to(dtype);
  c.obs.L = capture.obs.L.to(dtype);
  if (capture.obs.V.defined()) c.obs.V = capture.obs.V.to(dtype);
  return c;
}

bool rotated_split(const std::string& split) {
  TORCH_CHECK(split == "rotated" || split == "stride", "den: the held-out split must be rotated or stride, got '",
              split, "'");
  return split == "rotated";
}

std::vector<int64_t> held_out_images(int64_t m, int64_t stride, const std::string& split) {
  const bool rotate = rotated_split(split);
  std::vector<int64_t> out;
  if (stride <= 0) return out;
  for (int64_t j = 0; j < m; ++j)
    if ((j + (rotate ? j / stride : 0)) % stride == stride - 1) out.push_back(j);
  return out;
}

std::vector<int64_t> other_images(int64_t m, const std::vector<int64_t>& images) {
  std::vector<char> listed(static_cast<size_t>(std::max<int64_t>(m, 0)), 0);  // linear: captures of 1e6 images
  for (int64_t j : images)
    if (j >= 0 && j < m) listed[static_cast<size_t>(j)] = 1;
  std::vector<int64_t> out;
  for (int64_t j = 0; j < m; ++j)
    if (!listed[static_cast<size_t>(j)]) out.push_back(j);
  return out;
}

Observations select_images(const Observations& obs, const std::vector<int64_t>& images) {
  auto idx = torch::tensor(images, torch::kInt64);
  auto L = obs.L;
  if (L.dim() == 3 && L.size(1) == obs.m()) {
    // One irradiance per image broadcast over the points (DiLiGenT's lights): select from the one row and keep
    // it broadcast, instead of a [n_p, k, C] copy (prepare reads L through its strides).
    if (L.size(0) > 1 && L.stride(0) == 0) L = L.narrow(0, 0, 1).index_select(1, idx).expand({L.size(0), -1, -1});
    else L = L.index_select(1, idx).contiguous();
  }
  Observations out{obs.I.index_select(1, idx).contiguous(), obs.P.index_select(1, idx).contiguous(), L,
                   obs.M.index_select(1, idx).contiguous()};
  if (obs.V.defined()) out.V = obs.V.index_select(1, idx).contiguous();
  return out;
}

}  // namespace den
