// The table step's normal equations per NDF bin (modules/table_normal_equations.h): the CPU kernel.
#include <den/modules/table_normal_equations.h>

#include <den/modules/detail/basis_kernel.h>
#include <den/util/checks.h>

#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace den {
namespace {

/// Blocks of the points [begin, end): at most 16 of at least 64 points, a function of the range only, so that
/// the sums (added in block order) are the same at any thread count. Each block has its own [n_s, C, 3 n_c,
/// 3 n_c] buffer (n_c 3, n_s 90: 175 KB).
int64_t table_blocks(int64_t points) { return std::max<int64_t>(1, std::min<int64_t>(16, (points + 63) / 64)); }

template <typename scalar_t>
struct TableArgs {
  detail::BasisView<scalar_t> view;
  const scalar_t* z;         // [n_p, n_c]
  const scalar_t* radiance;  // [n_p, m, C]
  const scalar_t* target;    // [n_p, m, C]
  const bool* mask;          // [n_p, m]
  double* H;                 // [blocks, n_s, C, K3, K3], the upper triangle of each K3 x K3
  double* g;                 // [blocks, n_s, C, K3]
  int64_t begin, end, per_block;
};

/// One observation's rows (one per channel) into its bin's sums.
template <int64_t kC>
DEN_ALWAYS_INLINE void add_rows(int64_t n_c, const double* base, const double* G, double t, const double* I,
                                double* row, double* H, double* g) {
  const int64_t K3 = 3 * n_c;
  for (int64_t col = 0; col < kC; ++col) {
    for (int64_t c = 0; c < n_c; ++c) {
      const double gc = base[c * kC + col] * G[c * kC + col];
      row[3 * c + 0] = gc * (1.0 - t);
      row[3 * c + 1] = gc * t;
      row[3 * c + 2] = base[c * kC + col] * M_1_PI;
    }
    double* Hc = H + col * K3 * K3;
    double* gc = g + col * K3;
    for (int64_t u = 0; u < K3; ++u) {
      const double ru = row[u];
      for (int64_t v = u; v < K3; ++v) Hc[u * K3 + v] += ru * row[v];
      gc[u] += ru * I[col];
    }
  }
}

template <typename scalar_t, int64_t kC>
struct TableBlocks {
  static DEN_ALWAYS_INLINE void run(const TableArgs<scalar_t>& a, int64_t b_begin, int64_t b_end) {
    const auto& view = a.view;
    const int64_t n_c = view.n_c, m = view.m, n_s = view.n_s, K3 = 3 * n_c;
    std::vector<scalar_t> rho(view.kp()), w1(view.kp());
    std::vector<double> base(n_c * kC), G(n_c * kC), row(K3);
    for (int64_t blk = b_begin; blk < b_end; ++blk) {
      double* H = a.H + blk * n_s * kC * K3 * K3;
      double* g = a.g + blk * n_s * kC * K3;
      const int64_t x0 = a.begin + blk * a.per_block, x1 = std::min(a.end, x0 + a.per_block);
      for (int64_t x = x0; x < x1; ++x) {
        const scalar_t* zx = a.z + x * n_c;
        for (int64_t j = 0; j < m; ++j) {
          const int64_t obs = x * m + j;
          const scalar_t* r = a.radiance + obs * kC;
          if (!a.mask[obs] || !detail::any_light<kC>(r)) continue;  // masked, or no light: its rows are zero
          int64_t k0;
          scalar_t t;
          view.eval(obs, rho.data(), w1.data(), k0, t);
          double I[kC];
          for (int64_t col = 0; col < kC; ++col) I[col] = double(a.target[obs * kC + col]);
          for (int64_t c = 0; c < n_c; ++c)
            for (int64_t col = 0; col < kC; ++col) {
              base[c * kC + col] = double(zx[c]) * double(r[col]);  // z_c r
              G[c * kC + col] = double(w1[c * kC + col]);           // W1_c: what multiplies the NDF value
            }
          add_rows<kC>(n_c, base.data(), G.data(), double(t), I, row.data(), H + k0 * kC * K3 * K3,
                       g + k0 * kC * K3);
        }
      }
    }
  }
};

}  // namespace

void add_table_normal_equations(const TabulatedSvbrdf& model, const PreparedObservations& obs_in,
                                const torch::Tensor& z_in, int64_t begin, int64_t end, torch::Tensor& Hb,
                                torch::Tensor& gb) {
  model.check_terms(obs_in.terms, "add_table_normal_equations");
  const int64_t n_p = obs_in.n_p(), n_c = model.n_c(), C = model.channels(), n_s = model.basis().size(0) - 1;
  const int64_t K3 = 3 * n_c;
  TORCH_CHECK(obs_in.channels() == C, "add_table_normal_equations: the observations have ", obs_in.channels(),
              " channels, the model ", C);
  check_shape(z_in, "z", {n_p, n_c}, "[n_p, n_c], one row per point");
  TORCH_CHECK(0 <= begin && begin <= end && end <= n_p, "add_table_normal_equations: points [", begin, ", ", end,
              ") are not within the ", n_p, " points");
  const auto f64 = torch::dtype(torch::kFloat64);
  TORCH_CHECK(Hb.defined() && Hb.scalar_type() == torch::kFloat64 && Hb.is_contiguous() &&
                  Hb.sizes() == torch::IntArrayRef({n_s, C, K3, K3}),
              "add_table_normal_equations: Hb must be contiguous float64 [n_s, C, 3 n_c, 3 n_c] = [", n_s, ", ", C,
              ", ", K3, ", ", K3, "], got ", shape_string(Hb));
  TORCH_CHECK(gb.defined() && gb.scalar_type() == torch::kFloat64 && gb.is_contiguous() &&
                  gb.sizes() == torch::IntArrayRef({n_s, C, K3}),
              "add_table_normal_equations: gb must be contiguous float64 [n_s, C, 3 n_c] = [", n_s, ", ", C, ", ",
              K3, "], got ", shape_string(gb));
  if (begin == end) return;
  // In another dtype only the range is converted (a caller summing chunk by chunk converts each chunk once); the
  // blocks depend on the range's length only, so the sums are the same either way.
  PreparedObservations obs = obs_in;
  torch::Tensor z = z_in;
  int64_t first = begin, last = end;
  if (obs_in.dtype() != model.dtype()) {
    const auto rows = torch::arange(begin, end, torch::kInt64);
    obs = obs_in.select(rows).to(model.dtype());
    z = z_in.index_select(0, rows);
    first = 0;
    last = end - begin;
  }
  const int64_t blocks = table_blocks(end - begin);
  auto H = torch::zeros({blocks, n_s, C, K3, K3}, f64);
  auto g = torch::zeros({blocks, n_s, C, K3}, f64);
  const auto B = model.basis().detach();
  AT_DISPATCH_FLOATING_TYPES(B.scalar_type(), "add_table_normal_equations", [&] {
    std::vector<torch::Tensor> keep;
    auto zc = z.to(B.scalar_type()).contiguous();
    auto rc = obs.radiance.contiguous();
    auto ic = obs.target.contiguous();
    auto mc = obs.mask.contiguous();
    const TableArgs<scalar_t> args{detail::make_basis_view<scalar_t>(B, model.f0(), obs.terms, model.shadow(), keep),
                                   zc.data_ptr<scalar_t>(),
                                   rc.data_ptr<scalar_t>(),
                                   ic.data_ptr<scalar_t>(),
                                   mc.data_ptr<bool>(),
                                   H.data_ptr<double>(),
                                   g.data_ptr<double>(),
                                   first,
                                   last,
                                   (end - begin + blocks - 1) / blocks};
    at::parallel_for(0, blocks, 1, [&](int64_t b_begin, int64_t b_end) {
      detail::run_for_channels<TableBlocks, scalar_t>(C, args, b_begin, b_end);
    });
  });
  // The blocks in order, each K3 x K3 mirrored from its upper triangle.
  double* out_H = Hb.data_ptr<double>();
  double* out_g = gb.data_ptr<double>();
  const double* h = H.data_ptr<double>();
  const double* gg = g.data_ptr<double>();
  const int64_t nH = n_s * C * K3 * K3, ng = n_s * C * K3;
  std::vector<double> sum_H(nH, 0.0);
  for (int64_t blk = 0; blk < blocks; ++blk) {
    for (int64_t k = 0; k < nH; ++k) sum_H[k] += h[blk * nH + k];
    for (int64_t k = 0; k < ng; ++k) out_g[k] += gg[blk * ng + k];
  }
  for (int64_t s = 0; s < n_s * C; ++s) {
    const double* S = sum_H.data() + s * K3 * K3;
    double* O = out_H + s * K3 * K3;
    for (int64_t u = 0; u < K3; ++u)
      for (int64_t v = 0; v < K3; ++v) O[u * K3 + v] += u <= v ? S[u * K3 + v] : S[v * K3 + u];
  }
}

}  // namespace den
