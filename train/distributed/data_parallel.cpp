#include <den/train/distributed/data_parallel.h>

namespace den {

PointShard PointShard::of(int64_t total, int rank, int world_size) {
  TORCH_CHECK(world_size >= 1 && rank >= 0 && rank < world_size && total >= 0, "PointShard: rank ", rank, " of ",
              world_size, " over ", total, " points");
  PointShard s;
  s.total = total;
  const int64_t base = total / world_size, extra = total % world_size;
  s.begin = rank * base + std::min<int64_t>(rank, extra);
  s.end = s.begin + base + (rank < extra ? 1 : 0);
  return s;
}

torch::Tensor PointShard::indices() const { return torch::arange(begin, end, torch::kInt64); }

}  // namespace den

namespace den {

std::vector<double> reduce_step(const Communicator& communicator, const std::vector<torch::Tensor>& params,
                                const std::vector<double>& values) {
  std::vector<torch::Tensor> parts;
  parts.reserve(params.size() + 1);
  for (const auto& p : params)
    parts.push_back(p.grad().defined() ? p.grad().reshape(-1).to(torch::kFloat64)
                                       : torch::zeros({p.numel()}, torch::kFloat64));
  parts.push_back(torch::tensor(values, torch::kFloat64));
  auto flat = torch::cat(parts);
  communicator.sum(flat);
  int64_t offset = 0;
  for (const auto& p : params) {
    auto g = flat.narrow(0, offset, p.numel()).view(p.sizes()).to(p.scalar_type());
    auto& grad = const_cast<torch::Tensor&>(p).mutable_grad();
    if (grad.defined())
      grad.copy_(g);
    else
      grad = g.clone();  // its own storage: a view of the buffer could not be detached by zero_grad
    offset += p.numel();
  }
  auto tail = flat.narrow(0, offset, static_cast<int64_t>(values.size()));
  return std::vector<double>(tail.data_ptr<double>(), tail.data_ptr<double>() + tail.numel());
}

}  // namespace den
