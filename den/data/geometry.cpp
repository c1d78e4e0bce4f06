#include <den/data/geometry.h>

namespace den {

torch::Tensor cosines_from_directions(const torch::Tensor& n, const torch::Tensor& wi, const torch::Tensor& wo) {
  TORCH_CHECK(n.size(-1) == 3 && wi.size(-1) == 3 && wo.size(-1) == 3,
              "cosines_from_directions: n, wi and wo must end in 3 components, got ", n.sizes(), ", ", wi.sizes(),
              ", ", wo.sizes());
  auto sum = wi + wo;
  auto len = sum.norm(2, -1, true);
  // |i + o| -> 0 only when i = -o; 1e-12 of a unit-vector sum is far below any real capture's angles.
  auto h = torch::where(len > 1e-12, sum / len.clamp_min(1e-12), n);  // broadcasts to n, wi, wo
  auto dot = [](const torch::Tensor& a, const torch::Tensor& b) { return (a * b).sum(-1); };
  auto cols = torch::broadcast_tensors({dot(wi, n), dot(wo, n), dot(h, n), dot(wi, h)});
  return torch::stack(cols, -1);
}

torch::Tensor spherical_direction(const torch::Tensor& theta, const torch::Tensor& phi) {
  auto s = torch::sin(theta);
  return torch::stack({s * torch::cos(phi), s * torch::sin(phi), torch::cos(theta)}, -1);
}

}  // namespace den
