// A torch pipeline that embeds den: den's Re-Projection layer (a torch::nn module with its own autograd
// function) renders a capture from blend weights the consumer owns, under the consumer's own loss and its own
// torch::optim optimiser. Trains for a number of steps and fails unless the loss falls.
#include <den/data/synthetic.h>
#include <den/modules/reprojection.h>

#include <torch/torch.h>

#include <iostream>

int main() {
  torch::manual_seed(0);
  // Observations I, P, L, M of the 208 points of a 16 x 16 normal map under 12 lights, prepared once.
  auto capture = den::make_synthetic_capture(den::SyntheticOptions().resolution(16).m(12));
  const auto data = den::prepare(capture.obs, capture.brdf);

  // den's layer, started from tables 30 % off the truth; the weights z = softmax(logits) are the consumer's.
  den::ReProjection rp(den::TabulatedSvbrdf::neutral(3, 3, capture.brdf));
  rp->set_basis(capture.B_true * 1.3);
  auto logits = torch::zeros({data.n_p(), 3}, torch::requires_grad());

  // The consumer's loss: Huber on log(1 + I), over the valid observations only.
  auto loss_of = [&](const torch::Tensor& rendered) {
    auto valid = data.mask.unsqueeze(2).expand_as(rendered);
    return torch::smooth_l1_loss(torch::log1p(rendered.masked_select(valid)),
                                 torch::log1p(data.target.masked_select(valid)));
  };
  torch::optim::Adam optimiser({logits, rp->B}, torch::optim::AdamOptions(2e-2));
  double first = 0, last = 0;
  for (int step = 0; step < 150; ++step) {
    optimiser.zero_grad();
    auto loss = loss_of(rp->forward(torch::softmax(logits, 1), data));
    loss.backward();
    optimiser.step();
    rp->project();  // the tables stay non-negative (D >= 0, k_d >= 0)
    last = loss.item<double>();
    if (step == 0) first = last;
  }
  std::cout << "reprojection_fit: " << data.n_p() << " points, loss " << first << " -> " << last << std::endl;
  return std::isfinite(last) && last < 0.5 * first ? 0 : 1;
}
