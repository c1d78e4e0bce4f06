// A torch pipeline that embeds den: render a basis BRDF through the Re-Projection layer and take a gradient.
#include <den/data/synthetic.h>
#include <den/modules/den.h>

#include <iostream>

int main() {
  auto capture = den::make_synthetic_capture(den::SyntheticOptions().resolution(16).m(8));
  auto data = den::prepare(capture.obs, capture.brdf);
  den::Den model(den::DenOptions(3).brdf(capture.brdf));
  model->set_basis(capture.B_true);
  auto out = model->forward(data);
  auto loss = den::reconstruction_loss(out.rendered, data);
  loss.backward();
  const double g = model->rp->B.grad().abs().sum().item<double>();
  std::cout << "points " << data.n_p() << " loss " << loss.item<double>() << " |dB| " << g << std::endl;
  return (std::isfinite(loss.item<double>()) && std::isfinite(g)) ? 0 : 1;
}
