// The layers' kernels in their two clones (modules/detail/kernel_isa.h): the AVX2 + FMA clone and the baseline
// x86-64 one give the same values and gradients, for every model variant, colour count and dtype.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include <den/modules/kernel_isa.h>
#include <den/modules/distance_measure_function.h>
#include <den/modules/layer_cases.h>
#include <den/modules/reprojection_function.h>

namespace {
using den::KernelIsa;

/// DM's and RP's outputs and their gradients (dB of DM; dz and dB of RP) for one case, in one clone.
struct LayerRun {
  torch::Tensor d, dm_dB, rendered, rp_dz, rp_dB;
};

LayerRun run_layers(const den::LayerCase& c, torch::ScalarType dtype, KernelIsa isa) {
  den::set_kernel_isa(isa);
  den::Observations o{c.obs.I.to(dtype), c.obs.P.to(dtype), c.obs.L.to(dtype), c.obs.M};
  const auto obs = den::prepare(o, c.brdf, c.name);
  const den::TabulatedSvbrdf model(c.B.to(dtype).clone(), c.f0.to(dtype), c.brdf, c.name);
  auto gen = at::detail::createCPUGenerator(3);
  LayerRun r;
  auto B = c.B.to(dtype).clone().requires_grad_(true);
  r.d = den::distance_measure_layer(B, model, obs);
  (r.d * torch::randn(r.d.sizes(), gen, torch::dtype(dtype))).sum().backward();
  r.dm_dB = B.grad().clone();
  B.mutable_grad().zero_();
  auto z = c.z.to(dtype).clone().requires_grad_(true);
  r.rendered = den::reprojection(z, B, model, obs);
  (r.rendered * torch::randn(r.rendered.sizes(), gen, torch::dtype(dtype))).sum().backward();
  r.rp_dz = z.grad().clone();
  r.rp_dB = B.grad().clone();
  den::reset_kernel_isa();
  return r;
}

void expect_close(const torch::Tensor& a, const torch::Tensor& b, double rtol, const std::string& what) {
  ASSERT_EQ(a.sizes(), b.sizes()) << what;
  const double scale = b.abs().max().item<double>();
  EXPECT_GT(scale, 0.0) << what << ": all zero, nothing compared";
  const double gap = (a - b).abs().max().item<double>();
  EXPECT_LE(gap, rtol * scale) << what << ": the clones differ by " << gap << " against a largest value " << scale;
}
}  // namespace

TEST(KernelIsa, TheCpusBestCloneIsChosenAndABaselineRequestIsKept) {
  if (std::getenv("DEN_KERNEL_ISA") != nullptr) GTEST_SKIP() << "DEN_KERNEL_ISA is set: it chooses, not the CPU";
  den::reset_kernel_isa();
  EXPECT_EQ(den::kernel_isa(), den::cpu_has_avx2_fma() ? KernelIsa::Avx2Fma : KernelIsa::Baseline);
  den::set_kernel_isa(KernelIsa::Baseline);
  EXPECT_EQ(den::kernel_isa(), KernelIsa::Baseline);
  den::reset_kernel_isa();
  if (!den::cpu_has_avx2_fma())
    EXPECT_THROW(den::set_kernel_isa(KernelIsa::Avx2Fma), c10::Error);
}

TEST(KernelIsa, TheAvx2AndBaselineClonesGiveTheSameLayersAndGradients) {
  if (!den::cpu_has_avx2_fma()) GTEST_SKIP() << "this CPU has no AVX2 + FMA: only the baseline clone runs";
  den::BrdfOptions variants[4] = {den::BrdfOptions(), den::BrdfOptions().shadowing(false),
                                  den::BrdfOptions().fresnel(false), den::BrdfOptions().colocated(true)};
  const char* names[4] = {"default", "no shadowing", "no Fresnel", "co-located"};
  for (auto dtype : {torch::kFloat32, torch::kFloat64}) {
    const double rtol = dtype == torch::kFloat32 ? 2e-5 : 1e-12;
    for (int64_t C : {1, 3}) {
      for (int v = 0; v < 4; ++v) {
        // 37 points: the forward's and the backward's blocks end mid-way; n_c 5 and C: K is no multiple of 8.
        const auto c = den::random_layer_case(37, 11, 5, C, variants[v], torch::kFloat64, 11 + v);
        const auto fast = run_layers(c, dtype, KernelIsa::Avx2Fma);
        const auto base = run_layers(c, dtype, KernelIsa::Baseline);
        const std::string what = std::string(names[v]) + ", C " + std::to_string(C) + ", " +
                                 (dtype == torch::kFloat32 ? "float32" : "float64");
        expect_close(fast.d, base.d, rtol, what + ": DM");
        expect_close(fast.dm_dB, base.dm_dB, rtol, what + ": DM's dB");
        expect_close(fast.rendered, base.rendered, rtol, what + ": RP");
        expect_close(fast.rp_dz, base.rp_dz, rtol, what + ": RP's dz");
        expect_close(fast.rp_dB, base.rp_dB, rtol, what + ": RP's dB");
      }
    }
  }
}

#ifdef DEN_CLI_PATH
namespace {
/// `env den-core args` with its exit status and what it printed (stdout and stderr).
std::pair<int, std::string> run_den(const std::string& env, const std::string& args) {
  FILE* p = ::popen((env + " " + DEN_CLI_PATH + " " + args + " 2>&1").c_str(), "r");
  std::string text;
  char buf[4096];
  while (p && std::fgets(buf, sizeof buf, p)) text += buf;
  const int status = p ? ::pclose(p) : -1;
  return {status, text};
}
}  // namespace

TEST(KernelIsa, DenKernelIsaChoosesTheCloneAndMetricsRecordIt) {
  const auto dir = std::filesystem::temp_directory_path() / "den_kernel_isa_test";
  std::filesystem::remove_all(dir);
  const std::string fit = "--threads 2 fit --nc 3 --epochs 2 --seconds 0 --no-progress --out " + dir.string();
  const auto [status, text] = run_den("DEN_KERNEL_ISA=baseline", fit);
  ASSERT_EQ(status, 0) << text;
  std::ifstream in(dir / "metrics.json");
  ASSERT_TRUE(in) << "no metrics.json in " << dir;
  const auto metrics = nlohmann::json::parse(in);
  EXPECT_EQ(metrics.at("kernel_isa"), "baseline");
  const auto [bad_status, bad_text] = run_den("DEN_KERNEL_ISA=sse9", fit + "2");
  EXPECT_NE(bad_status, 0);
  EXPECT_NE(bad_text.find("DEN_KERNEL_ISA is 'sse9'; expected baseline or avx2"), std::string::npos) << bad_text;
  std::filesystem::remove_all(dir);
  std::filesystem::remove_all(dir.string() + "2");
}
#endif
