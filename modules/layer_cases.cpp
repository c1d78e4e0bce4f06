#include <den/modules/layer_cases.h>

#include <den/data/geometry.h>

namespace den {
namespace {
constexpr double kDeg = M_PI / 180.0;

torch::Tensor uniform(const std::vector<int64_t>& shape, double lo, double hi, at::Generator& gen) {
  return torch::rand(shape, gen, torch::dtype(torch::kFloat64)) * (hi - lo) + lo;
}

torch::Tensor random_basis(int64_t n_s, int64_t n_c, int64_t C, at::Generator& gen) {
  auto B = torch::zeros({n_s + 1, n_c, C}, torch::kFloat64);
  auto theta = ndf_sample_angles(n_s);
  for (int64_t c = 0; c < n_c; ++c) {
    const double alpha = 0.15 + 0.35 * static_cast<double>(c) / std::max<int64_t>(1, n_c - 1);
    auto lobe = beckmann_ndf(theta, alpha).unsqueeze(1) * uniform({1, C}, 0.2, 0.8, gen);
    B.narrow(0, 0, n_s).select(1, c).copy_(lobe + uniform({n_s, C}, 0.0, 0.05, gen));
  }
  B[n_s].copy_(uniform({n_c, C}, 0.1, 0.9, gen));
  return B;
}

// Grazing and zero cosines, theta_h = 0 and theta_h -> 90 degrees, in the local frame (n = z): 75 direction
// pairs as 15 points x 5 images, every observation valid.
LayerCase grazing_case(const BrdfOptions& brdf, torch::ScalarType dtype, uint64_t seed) {
  const std::vector<double> cosines = {0.0, 1e-7, 1e-3, 0.5, 1.0};
  std::vector<torch::Tensor> wi_list, wo_list;
  for (double ci : cosines)
    for (double co : cosines)
      for (double phi : {0.0, 0.5 * M_PI, M_PI}) {
        const double si = std::sqrt(1 - ci * ci), so = std::sqrt(1 - co * co);
        wi_list.push_back(torch::tensor({si, 0.0, ci}, torch::kFloat64));
        wo_list.push_back(torch::tensor({so * std::cos(phi), so * std::sin(phi), co}, torch::kFloat64));
      }
  auto wi = torch::stack(wi_list).view({-1, 5, 3});
  auto wo = torch::stack(wo_list).view({-1, 5, 3});
  auto n = torch::tensor({0.0, 0.0, 1.0}, torch::kFloat64).view({1, 1, 3});
  auto P = cosines_from_directions(n, wi, wo);
  const int64_t n_p = P.size(0);
  auto c = random_layer_case(n_p, 5, 3, 3, brdf, dtype, seed);
  c.obs.P = P.to(dtype);
  c.obs.M = torch::ones({n_p, 5}, torch::kBool);
  return c;
}
}  // namespace

void PrintTo(const LayerCase& c, std::ostream* os) { *os << c.name; }

LayerCase random_layer_case(int64_t n_p, int64_t m, int64_t n_c, int64_t C, const BrdfOptions& brdf,
                            torch::ScalarType dtype, uint64_t seed) {
  auto gen = at::detail::createCPUGenerator(seed);
  auto n = spherical_direction(uniform({n_p}, 0.0, 75.0 * kDeg, gen), uniform({n_p}, 0.0, 2 * M_PI, gen));
  auto wi = spherical_direction(uniform({m}, 0.0, 70.0 * kDeg, gen), uniform({m}, 0.0, 2 * M_PI, gen));
  auto wo = torch::tensor({0.0, 0.0, 1.0}, torch::kFloat64);
  auto P = cosines_from_directions(n.unsqueeze(1), wi.unsqueeze(0), wo.view({1, 1, 3}));
  LayerCase c;
  c.name = "random";
  c.brdf = brdf;
  c.obs.M = (P.select(2, 0) > 0) & (P.select(2, 1) > 0);
  if (brdf.colocated()) P = P.narrow(2, 0, 1);
  c.obs.P = P.to(dtype);
  c.obs.I = uniform({n_p, m, C}, 0.0, 1.0, gen).to(dtype);
  c.obs.L = uniform({n_p, m, C}, 0.5, 1.5, gen).to(dtype);
  c.B = random_basis(brdf.n_s(), n_c, C, gen).to(dtype);
  c.z = torch::softmax(torch::randn({n_p, n_c}, gen, torch::dtype(torch::kFloat64)), 1).to(dtype);
  c.f0 = uniform({n_c}, 0.02, 0.1, gen).to(dtype);
  return c;
}

std::vector<LayerCase> extreme_layer_cases(torch::ScalarType dtype, uint64_t seed) {
  auto small = BrdfOptions().n_s(16).n_t(8);
  std::vector<LayerCase> cases;
  auto add = [&](const std::string& name, LayerCase c) {
    c.name = name;
    cases.push_back(std::move(c));
  };
  auto base = [&](const BrdfOptions& o = BrdfOptions().n_s(16).n_t(8), int64_t n_c = 3, int64_t C = 3) {
    return random_layer_case(6, 5, n_c, C, o, dtype, seed);
  };
  const int64_t n_s = small.n_s();

  add("grazing-and-normal-angles", grazing_case(small, dtype, seed));
  {
    auto c = base();
    c.B.narrow(0, 0, n_s).zero_();
    c.B[0].fill_(1e3);
    add("delta-ndf", c);
  }
  {
    auto c = base();
    c.B.narrow(0, 0, n_s).zero_();
    c.exact_fd_resolvable = false;
    add("zero-ndf", c);
  }
  {
    auto c = base();
    c.B[n_s].zero_();
    add("kd-zero", c);
  }
  {
    auto c = base();
    c.obs.I.zero_();
    add("pixels-zero", c);
  }
  {
    auto c = base();
    c.obs.I.fill_(1e4);
    c.exact_fd_resolvable = false;
    add("pixels-1e4", c);
  }
  {  // A dim light: the pixels scale with it.
    auto c = base();
    c.obs.L.fill_(1e-6);
    c.obs.I.mul_(1e-6);
    add("light-1e-6", c);
  }
  {
    auto c = base();
    c.z = torch::zeros_like(c.z);
    c.z.select(1, 0).fill_(1.0);
    add("z-one-hot", c);
  }
  {
    auto c = base();
    c.z.fill_(1.0 / 3.0);
    add("z-uniform", c);
  }
  add("nc-1", base(small, 1));
  {
    auto c = base();
    c.obs.M.narrow(0, 0, 2).fill_(false);  // two points without any valid observation
    c.obs.M.select(1, 0).fill_(false);     // one image masked everywhere
    add("masked-points-and-image", c);
  }
  add("colocated", base(BrdfOptions(small).colocated(true)));
  add("no-shadowing", base(BrdfOptions(small).shadowing(false)));
  add("no-fresnel", base(BrdfOptions(small).fresnel(false)));
  add("grey", base(small, 3, 1));
  return cases;
}

}  // namespace den
