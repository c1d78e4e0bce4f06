// den's layers inside a larger torch::nn graph: a module of the consumer's own (an MLP from each point's normal)
// upstream of the blend weights z, den's Re-Projection layer downstream, trained end to end with torch::optim.
// The gradient flows through den's explicit backward (Eq. 11) into the consumer's module. Fails unless the loss
// falls and the upstream module's weights received a gradient.
#include <den/data/synthetic.h>
#include <den/modules/den.h>

#include <torch/torch.h>

#include <iostream>

/// normal [n_p, 3] -> z [n_p, n_c]: the consumer's module, and den's RP after it.
struct NormalsToRenderingImpl : torch::nn::Module {
  NormalsToRenderingImpl(int64_t n_c, const den::BrdfOptions& brdf)
      : upstream(register_module("upstream", torch::nn::Sequential(torch::nn::Linear(3, 32), torch::nn::Tanh(),
                                                                   torch::nn::Linear(32, n_c)))),
        rp(register_module("rp", den::ReProjection(den::TabulatedSvbrdf::neutral(n_c, 3, brdf)))) {}

  /// I^ [n_p, m, C] of the observations `obs` of the points with normals `normals`.
  torch::Tensor forward(const torch::Tensor& normals, const den::PreparedObservations& obs) {
    return rp->forward(torch::softmax(upstream->forward(normals), 1), obs);
  }

  torch::nn::Sequential upstream;
  den::ReProjection rp;
};
TORCH_MODULE(NormalsToRendering);

int main() {
  torch::manual_seed(0);
  // Regions of one material each, split by the normal's azimuth: what an MLP of the normal can learn.
  auto capture = den::make_synthetic_capture(den::SyntheticOptions().resolution(16).m(12));
  const auto data = den::prepare(capture.obs, capture.brdf);
  NormalsToRendering net(3, capture.brdf);
  net->rp->set_basis(capture.B_true);
  torch::optim::Adam optimiser(net->parameters(), torch::optim::AdamOptions(1e-2));
  double first = 0, last = 0;
  for (int step = 0; step < 200; ++step) {
    optimiser.zero_grad();
    auto loss = den::reconstruction_loss(net->forward(capture.normals, data), data);  // den's Eq. 10
    loss.backward();
    optimiser.step();
    net->rp->project();
    last = loss.item<double>();
    if (step == 0) first = last;
  }
  const auto& w = net->upstream->ptr(0)->as<torch::nn::Linear>()->weight;
  const bool reached = w.grad().defined() && w.grad().abs().sum().item<double>() > 0;
  std::cout << "upstream_module: loss " << first << " -> " << last << ", gradient at the upstream module "
            << (reached ? "yes" : "no") << std::endl;
  return std::isfinite(last) && last < 0.5 * first && reached ? 0 : 1;
}
