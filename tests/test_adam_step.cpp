// The fused Adam step (train/adam_step.h): torch::optim::Adam's update to the bit, and its fall-back.
#include <gtest/gtest.h>

#include <den/train/adam_step.h>

#include <string>
#include <vector>

namespace {
/// Two optimisers over equal copies of the same parameters: torch's step on one, den's on the other.
struct AdamPair {
  std::vector<torch::Tensor> ours, theirs;
  std::unique_ptr<torch::optim::Adam> ours_adam, theirs_adam;
};

/// Parameters of sizes that end mid-vector (7, 33) and whole ones, in two groups with their own rates (as the
/// trainer's encoder and tables), with `options` for the second group.
AdamPair make_adam_pair(torch::ScalarType dtype, const torch::optim::AdamOptions& second) {
  AdamPair a;
  auto gen = at::detail::createCPUGenerator(5);
  for (int64_t n : {7, 33, 256, 1000}) {
    auto t = torch::randn({n}, gen, torch::dtype(dtype));
    a.ours.push_back(t.clone().requires_grad_(true));
    a.theirs.push_back(t.clone().requires_grad_(true));
  }
  auto groups = [&](std::vector<torch::Tensor>& p) {
    std::vector<torch::optim::OptimizerParamGroup> g;
    g.emplace_back(std::vector<torch::Tensor>{p[0], p[1], p[2]}, std::make_unique<torch::optim::AdamOptions>(3e-3));
    g.emplace_back(std::vector<torch::Tensor>{p[3]}, std::make_unique<torch::optim::AdamOptions>(second));
    return g;
  };
  a.ours_adam = std::make_unique<torch::optim::Adam>(groups(a.ours));
  a.theirs_adam = std::make_unique<torch::optim::Adam>(groups(a.theirs));
  return a;
}

/// `steps` steps with the same random gradients on both sides (each step's scale varies, and the second tensor
/// has no gradient every third step: Adam skips it and its step count stays behind).
void run_adam_steps(AdamPair& a, int steps) {
  auto gen = at::detail::createCPUGenerator(9);
  for (int s = 0; s < steps; ++s) {
    for (size_t k = 0; k < a.ours.size(); ++k) {
      if (k == 1 && s % 3 == 2) {
        a.ours[k].mutable_grad() = torch::Tensor();
        a.theirs[k].mutable_grad() = torch::Tensor();
        continue;
      }
      auto g = torch::randn(a.ours[k].sizes(), gen, a.ours[k].options()) * double(1 + s % 7);
      a.ours[k].mutable_grad() = g.clone();
      a.theirs[k].mutable_grad() = g.clone();
    }
    den::adam_step(*a.ours_adam);
    a.theirs_adam->step();
  }
}

const torch::optim::AdamParamState& adam_state_of(torch::optim::Adam& adam, const torch::Tensor& p) {
  auto& s = adam.state().at(c10::guts::to_string(p.unsafeGetTensorImpl()));
  return static_cast<const torch::optim::AdamParamState&>(*s);
}

void expect_same_adam(AdamPair& a) {
  for (size_t k = 0; k < a.ours.size(); ++k) {
    const std::string what = "tensor " + std::to_string(k);
    EXPECT_TRUE(torch::equal(a.ours[k].detach(), a.theirs[k].detach())) << what << ": parameters differ";
    const auto& so = adam_state_of(*a.ours_adam, a.ours[k]);
    const auto& st = adam_state_of(*a.theirs_adam, a.theirs[k]);
    EXPECT_EQ(so.step(), st.step()) << what;
    EXPECT_TRUE(torch::equal(so.exp_avg(), st.exp_avg())) << what << ": first moments differ";
    EXPECT_TRUE(torch::equal(so.exp_avg_sq(), st.exp_avg_sq())) << what << ": second moments differ";
  }
}
}  // namespace

TEST(AdamStep, GivesTorchsAdamUpdateBitForBit) {
  for (auto dtype : {torch::kFloat32, torch::kFloat64}) {
    SCOPED_TRACE(dtype == torch::kFloat32 ? "float32" : "float64");
    auto a = make_adam_pair(dtype, torch::optim::AdamOptions(5e-2).betas({0.8, 0.99}).eps(1e-6));
    ASSERT_TRUE(den::adam_step_fuses(*a.ours_adam));
    run_adam_steps(a, 200);
    // The parameters moved (a step that did nothing would agree too).
    auto gen = at::detail::createCPUGenerator(5);
    EXPECT_FALSE(torch::equal(a.ours[0].detach(), torch::randn({7}, gen, torch::dtype(dtype))));
    expect_same_adam(a);
    EXPECT_EQ(adam_state_of(*a.ours_adam, a.ours[0]).step(), 200);
    EXPECT_LT(adam_state_of(*a.ours_adam, a.ours[1]).step(), 200);  // skipped where it had no gradient
  }
}

TEST(AdamStep, FallsBackToTorchsStepWhereItCannotFuse) {
  auto decayed = make_adam_pair(torch::kFloat32, torch::optim::AdamOptions(1e-2).weight_decay(1e-3));
  EXPECT_FALSE(den::adam_step_fuses(*decayed.ours_adam));
  run_adam_steps(decayed, 20);
  expect_same_adam(decayed);
  auto ams = make_adam_pair(torch::kFloat32, torch::optim::AdamOptions(1e-2).amsgrad(true));
  EXPECT_FALSE(den::adam_step_fuses(*ams.ours_adam));
  run_adam_steps(ams, 20);
  expect_same_adam(ams);
  // A gradient that is not contiguous (a transposed view) is not read as if it were.
  auto p = torch::randn({4, 3}).requires_grad_(true);
  torch::optim::Adam adam({p}, torch::optim::AdamOptions(1e-2));
  p.mutable_grad() = torch::randn({3, 4}).t();
  EXPECT_FALSE(den::adam_step_fuses(adam));
}
