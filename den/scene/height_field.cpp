#include <den/scene/height_field.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>
#include <vector>

namespace den {
namespace {

/// A neighbour edge of the point set: points i -> j (i < j), target difference g for z_j - z_i, robust weight w.
struct Edge {
  int64_t i, j;
  double g, w;
};

std::string describe(const torch::Tensor& t) {
  return t.defined() ? c10::str(t.sizes(), " ", t.scalar_type()) : "an undefined tensor";
}

/// The point at pixel p, or -1 if p is not in the set (pix strictly increasing).
int64_t find_point(const int64_t* pix, int64_t n, int64_t p) {
  const int64_t* it = std::lower_bound(pix, pix + n, p);
  return it != pix + n && *it == p ? it - pix : -1;
}

void check_options(const NormalIntegrationOptions& o) {
  TORCH_CHECK(o.min_nz() > 0 && o.min_nz() <= 1, "integrate_normals: options.min_nz must be in (0, 1], got ",
              o.min_nz());
  TORCH_CHECK(o.reweight_iterations() >= 0, "integrate_normals: options.reweight_iterations must be >= 0, got ",
              o.reweight_iterations());
  TORCH_CHECK(o.cauchy_scale() > 0 && std::isfinite(o.cauchy_scale()),
              "integrate_normals: options.cauchy_scale must be positive, got ", o.cauchy_scale());
  TORCH_CHECK(o.max_cg_iterations() > 0, "integrate_normals: options.max_cg_iterations must be positive, got ",
              o.max_cg_iterations());
  TORCH_CHECK(o.cg_tolerance() >= 0, "integrate_normals: options.cg_tolerance must be >= 0, got ", o.cg_tolerance());
}

/// Checks pixel indices (1-D int64, strictly increasing, inside the image), `what` naming them in messages;
/// returns them contiguous on the CPU.
torch::Tensor checked_pixels(const torch::Tensor& pixel_index, int64_t height, int64_t width, const char* what) {
  TORCH_CHECK(pixel_index.defined() && pixel_index.dim() == 1 && pixel_index.scalar_type() == torch::kInt64, what,
              " must be a 1-D int64 tensor [n_p], got ", describe(pixel_index));
  torch::Tensor pix = pixel_index.cpu().contiguous();
  const int64_t* p = pix.data_ptr<int64_t>();
  for (int64_t i = 0; i < pix.size(0); ++i) {
    TORCH_CHECK(p[i] >= 0 && p[i] < height * width, what, "[", i, "] = ", p[i], " is outside the ", height, " x ",
                width, " image");
    TORCH_CHECK(i == 0 || p[i] > p[i - 1], what, " must be strictly increasing, but ", what, "[", i, "] = ", p[i],
                " follows ", p[i - 1]);
  }
  return pix;
}

/// Checks the normals ([n, 3] float32 or float64, finite, n_z > 0); returns them as contiguous float64 on the CPU.
torch::Tensor checked_normals(const torch::Tensor& normals, int64_t n) {
  TORCH_CHECK(normals.defined() && normals.dim() == 2 && normals.size(0) == n && normals.size(1) == 3,
              "integrate_normals: normals must be [n_p, 3] = [", n, ", 3] (n_p from pixel_index), got ",
              describe(normals));
  TORCH_CHECK(normals.scalar_type() == torch::kFloat || normals.scalar_type() == torch::kDouble,
              "integrate_normals: normals must be float32 or float64, got ", normals.scalar_type());
  torch::Tensor nd = normals.detach().to(torch::kCPU, torch::kFloat64).contiguous();
  const double* v = nd.data_ptr<double>();
  for (int64_t i = 0; i < n; ++i) {
    const double* q = v + 3 * i;
    const bool finite = std::isfinite(q[0]) && std::isfinite(q[1]) && std::isfinite(q[2]);
    TORCH_CHECK(finite && q[2] > 0, "integrate_normals: normals[", i, "] = (", q[0], ", ", q[1], ", ", q[2], ") ",
                finite ? "has n_z <= 0 (faces away from the camera or is edge-on)" : "is not finite");
  }
  return nd;
}

/// The 4-neighbour edges in the documented order (point by point; its right, then its lower neighbour), each
/// with the mean of its two points' slopes along it as target and weight 1.
std::vector<Edge> build_edges(const int64_t* pix, const double* nrm, int64_t n, int64_t height, int64_t width,
                              double min_nz) {
  // The slopes dz/dx = -n_x / n_z and dz/d(row) = +n_y / n_z of the normal scaled to unit length (so that
  // min_nz means the same whatever the input's length), n_z clamped from below at min_nz: near an occluding
  // contour n_z -> 0 and the slope would be unbounded; clamped, |slope| <= |n_x| / min_nz <= 1 / min_nz.
  std::vector<double> sx(static_cast<size_t>(n)), sr(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) {
    const double* q = nrm + 3 * i;
    const double len = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);  // >= n_z > 0
    const double nz = std::max(q[2] / len, min_nz);
    sx[i] = -q[0] / len / nz;
    sr[i] = q[1] / len / nz;
  }
  std::vector<Edge> edges;
  edges.reserve(static_cast<size_t>(2 * n));
  for (int64_t i = 0; i < n; ++i) {
    const int64_t p = pix[i], r = p / width, c = p % width;
    if (c + 1 < width && i + 1 < n && pix[i + 1] == p + 1) edges.push_back({i, i + 1, 0.5 * (sx[i] + sx[i + 1]), 1});
    const int64_t j = r + 1 < height ? find_point(pix, n, p + width) : -1;
    if (j >= 0) edges.push_back({i, j, 0.5 * (sr[i] + sr[j]), 1});
  }
  return edges;
}

/// One multigrid level: a weighted graph Laplacian (A x)_i = d_i x_i - sum_j w_ij x_j in symmetric CSR form,
/// built from its links (i, j), i < j, each slot[2k], slot[2k + 1] its two CSR entries. Its nodes carry grid
/// coordinates: node (r, c) of level l stands for the pixels with row >> l == r and col >> l == c; parent is the
/// node of the next level containing it, link_parent the next level's link a link adds its weight to (or -1).
struct Level {
  std::vector<int64_t> start, nbr, slot, row, col, parent, link_i, link_j, link_parent;
  std::vector<int64_t> order;  ///< the nodes with links, those with row + col even first (red-black ordering)
  std::vector<double> link_w, w, diag, inv_diag, rhs, sol, res;
  int64_t size() const { return static_cast<int64_t>(row.size()); }
};

/// A level's structure from its node coordinates and distinct links i < j (weights: Multigrid::set_edge_weights).
Level make_level(std::vector<int64_t> row, std::vector<int64_t> col, std::vector<int64_t> li, std::vector<int64_t> lj) {
  Level L;
  const size_t n = row.size(), m = li.size();
  L.start.assign(n + 1, 0);
  for (size_t k = 0; k < m; ++k) ++L.start[li[k] + 1], ++L.start[lj[k] + 1];
  std::partial_sum(L.start.begin(), L.start.end(), L.start.begin());
  std::vector<int64_t> fill(L.start.begin(), L.start.end() - 1);
  L.nbr.resize(2 * m), L.slot.resize(2 * m), L.w.resize(2 * m);
  for (size_t k = 0; k < m; ++k) {
    L.slot[2 * k] = fill[li[k]]++, L.nbr[L.slot[2 * k]] = lj[k];
    L.slot[2 * k + 1] = fill[lj[k]]++, L.nbr[L.slot[2 * k + 1]] = li[k];
  }
  // A node without links has no equation to relax (its right-hand side is zero: it is a union of whole connected
  // components, over which residuals sum to zero), so it is left out of the smoother's order.
  for (int parity = 0; parity < 2; ++parity)
    for (size_t i = 0; i < n; ++i)
      if (L.start[i + 1] > L.start[i] && ((row[i] + col[i]) & 1) == parity) L.order.push_back(static_cast<int64_t>(i));
  L.row = std::move(row), L.col = std::move(col), L.link_i = std::move(li), L.link_j = std::move(lj);
  L.link_w.assign(m, 0.0), L.diag.assign(n, 0.0), L.inv_diag = L.diag, L.rhs = L.diag, L.sol = L.diag, L.res = L.diag;
  return L;
}

/// Connected components of the point set through the edges: id per point and each component's size.
struct Components {
  std::vector<int64_t> id, size;

  Components(int64_t n, const std::vector<Edge>& edges) : id(static_cast<size_t>(n)) {
    std::vector<int64_t> up(static_cast<size_t>(n)), label(static_cast<size_t>(n), -1);
    std::iota(up.begin(), up.end(), 0);
    auto root = [&](int64_t a) {
      while (up[a] != a) a = up[a] = up[up[a]];  // path halving
      return a;
    };
    for (const Edge& e : edges) up[root(e.i)] = root(e.j);
    for (int64_t i = 0; i < n; ++i) {
      int64_t& l = label[root(i)];
      if (l < 0) l = static_cast<int64_t>(size.size()), size.push_back(0);
      id[i] = l;
      ++size[l];
    }
  }

  /// Subtracts from v its mean over each component.
  void remove_means(std::vector<double>& v) const {
    std::vector<double> sum(size.size(), 0.0);
    for (size_t i = 0; i < v.size(); ++i) sum[id[i]] += v[i];
    for (size_t c = 0; c < sum.size(); ++c) sum[c] /= static_cast<double>(size[c]);
    for (size_t i = 0; i < v.size(); ++i) v[i] -= sum[id[i]];
  }
};

/// The next level: the nodes of each 2 x 2 block of grid cells become one node (so the hierarchy ends after
/// log2(max(H, W)) levels in a single node, whatever the mask), linked where any of their nodes are (the Galerkin
/// coarse operator of a Laplacian is the Laplacian of the quotient graph, weights between aggregates summed);
/// sets f.parent and f.link_parent.
Level coarsen(Level& f) {
  const int64_t n = f.size();
  int64_t wc = 1;
  for (int64_t c : f.col) wc = std::max(wc, (c >> 1) + 1);
  std::vector<int64_t> key(static_cast<size_t>(n)), order(static_cast<size_t>(n)), row, col, li, lj;
  for (int64_t i = 0; i < n; ++i) key[i] = (f.row[i] >> 1) * wc + (f.col[i] >> 1);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int64_t a, int64_t b) { return key[a] < key[b]; });
  f.parent.assign(static_cast<size_t>(n), 0);
  for (int64_t k = 0; k < n; ++k) {
    const int64_t i = order[k];
    if (k == 0 || key[i] != key[order[k - 1]]) row.push_back(f.row[i] >> 1), col.push_back(f.col[i] >> 1);
    f.parent[i] = static_cast<int64_t>(row.size()) - 1;
  }
  std::vector<std::array<int64_t, 3>> cross;  // (coarse i < coarse j, fine link) of the links between aggregates
  for (size_t k = 0; k < f.link_i.size(); ++k) {
    const int64_t a = f.parent[f.link_i[k]], b = f.parent[f.link_j[k]];
    if (a != b) cross.push_back({std::min(a, b), std::max(a, b), static_cast<int64_t>(k)});
  }
  std::sort(cross.begin(), cross.end());
  f.link_parent.assign(f.link_i.size(), -1);
  for (size_t k = 0; k < cross.size(); ++k) {
    if (k == 0 || cross[k][0] != cross[k - 1][0] || cross[k][1] != cross[k - 1][1])
      li.push_back(cross[k][0]), lj.push_back(cross[k][1]);
    f.link_parent[cross[k][2]] = static_cast<int64_t>(li.size()) - 1;
  }
  return make_level(std::move(row), std::move(col), std::move(li), std::move(lj));
}

/// One Gauss-Seidel sweep on A sol = rhs in red-black order, forward or backward. Every link of a level joins
/// grid neighbours (aggregating 2 x 2 blocks keeps a 4-neighbour grid), so nodes of one colour are independent:
/// no chain of dependent divisions, and forward then backward is a symmetric smoother.
void sweep(Level& L, bool forward) {
  const int64_t n = static_cast<int64_t>(L.order.size());
  for (int64_t k = 0; k < n; ++k) {
    const int64_t i = L.order[forward ? k : n - 1 - k];
    double s = L.rhs[i];
    for (int64_t t = L.start[i]; t < L.start[i + 1]; ++t) s += L.w[t] * L.sol[L.nbr[t]];
    L.sol[i] = s * L.inv_diag[i];
  }
}

/// y = A x on a level.
void multiply(const Level& L, const std::vector<double>& x, std::vector<double>& y) {
  for (int64_t i = 0; i < L.size(); ++i) {
    double s = L.diag[i] * x[i];
    for (int64_t t = L.start[i]; t < L.start[i + 1]; ++t) s -= L.w[t] * x[L.nbr[t]];
    y[i] = s;
  }
}

/// The preconditioner: one V-cycle of unsmoothed aggregation, forward Gauss-Seidel before and backward after the
/// coarse correction, so that it is symmetric; coarsened down to a single node, whose solve is trivial.
class Multigrid {
 public:
  /// Over-correction: interpolating piecewise-constantly, the plain coarse correction falls short on smooth errors;
  /// scaling it by a factor between 1.5 and 2 is the usual remedy with unsmoothed aggregation. With 1.8 the
  /// conjugate-gradient iterations of a 300 x 300 hemisphere drop from 260 to 77. Any positive factor keeps the
  /// cycle symmetric positive definite (its coarse part stays semi-definite, the smoother a contraction).
  static constexpr double kOverCorrection = 1.8;

  explicit Multigrid(Level fine) {
    levels_.push_back(std::move(fine));
    while (levels_.back().size() > 1) {
      Level next = coarsen(levels_.back());
      levels_.push_back(std::move(next));
    }
  }

  /// The fine level's link weights (its links are the edges, in order), summed into the coarser levels', and
  /// each level's CSR weights, diagonal and inverse diagonal.
  void set_edge_weights(const std::vector<Edge>& edges) {
    for (size_t k = 0; k < edges.size(); ++k) levels_[0].link_w[k] = edges[k].w;
    for (size_t l = 0; l < levels_.size(); ++l) {
      Level& L = levels_[l];
      std::fill(L.diag.begin(), L.diag.end(), 0.0);
      for (size_t k = 0; k < L.link_w.size(); ++k) {
        L.w[L.slot[2 * k]] = L.w[L.slot[2 * k + 1]] = L.link_w[k];
        L.diag[L.link_i[k]] += L.link_w[k], L.diag[L.link_j[k]] += L.link_w[k];
      }
      for (const int64_t i : L.order) L.inv_diag[i] = 1 / L.diag[i];  // > 0: weights are positive
      if (l + 1 == levels_.size()) break;
      std::vector<double>& next = levels_[l + 1].link_w;
      std::fill(next.begin(), next.end(), 0.0);
      for (size_t k = 0; k < L.link_w.size(); ++k)
        if (L.link_parent[k] >= 0) next[L.link_parent[k]] += L.link_w[k];
    }
  }

  const Level& fine() const { return levels_[0]; }

  /// e = B r, B the V-cycle (r is borrowed, not changed).
  void apply(std::vector<double>& r, std::vector<double>& e) {
    levels_[0].rhs.swap(r);
    cycle(0);
    levels_[0].rhs.swap(r);
    e.swap(levels_[0].sol);
  }

 private:
  void cycle(size_t l) {
    Level& L = levels_[l];
    if (l + 1 == levels_.size()) {  // a single node (or none): its Laplacian is 0, the right-hand side 0 too
      std::fill(L.sol.begin(), L.sol.end(), 0.0);
      return;
    }
    std::fill(L.sol.begin(), L.sol.end(), 0.0);
    sweep(L, true);
    multiply(L, L.sol, L.res);
    Level& C = levels_[l + 1];
    std::fill(C.rhs.begin(), C.rhs.end(), 0.0);
    for (int64_t i = 0; i < L.size(); ++i) C.rhs[L.parent[i]] += L.rhs[i] - L.res[i];
    cycle(l + 1);
    for (int64_t i = 0; i < L.size(); ++i) L.sol[i] += kOverCorrection * C.sol[L.parent[i]];
    sweep(L, false);
  }

  std::vector<Level> levels_;
};

double dot(const std::vector<double>& a, const std::vector<double>& b) {
  return std::inner_product(a.begin(), a.end(), b.begin(), 0.0);
}

/// Solves A z = b (A singular, b summing to zero over each component) by preconditioned conjugate gradient from
/// the given z. The residual is kept free of per-component means (exact arithmetic would keep it so; rounding
/// would otherwise slowly make the system inconsistent). Returns the iterations used; `converged` says whether
/// the tolerance was reached.
int64_t solve(Multigrid& mg, const std::vector<double>& b, std::vector<double>& z, const Components& comp,
              const NormalIntegrationOptions& o, bool& converged) {
  const size_t n = b.size();
  std::vector<double> r(n), q(n), s(n), p;
  multiply(mg.fine(), z, q);
  for (size_t i = 0; i < n; ++i) r[i] = b[i] - q[i];
  comp.remove_means(r);
  const double stop = o.cg_tolerance() * std::sqrt(dot(b, b));
  mg.apply(r, s);
  p = s;
  double rs = dot(r, s);
  int64_t k = 0;
  for (; k < o.max_cg_iterations(); ++k) {
    if (std::sqrt(dot(r, r)) <= stop) break;
    multiply(mg.fine(), p, q);
    const double pq = dot(p, q);
    if (!(pq > 0)) break;  // p in the null space: nothing left to reduce (r is zero up to rounding)
    const double alpha = rs / pq;
    for (size_t i = 0; i < n; ++i) z[i] += alpha * p[i], r[i] -= alpha * q[i];
    comp.remove_means(r);
    mg.apply(r, s);
    const double rs_next = dot(r, s);
    for (size_t i = 0; i < n; ++i) p[i] = s[i] + (rs_next / rs) * p[i];
    rs = rs_next;
  }
  converged = std::sqrt(dot(r, r)) <= stop;
  comp.remove_means(z);
  return k;
}

/// The normal equations' right-hand side b = D^T W g (D the edge-point incidence matrix, +1 at j, -1 at i).
std::vector<double> right_hand_side(const std::vector<Edge>& edges, int64_t n) {
  std::vector<double> b(static_cast<size_t>(n), 0.0);
  for (const Edge& e : edges) b[e.i] -= e.w * e.g, b[e.j] += e.w * e.g;
  return b;
}

double residual(const Edge& e, const std::vector<double>& z) { return z[e.j] - z[e.i] - e.g; }

/// The mesh's triangles [n_t, 3] int32 over the points `pix` (strictly increasing) of an h x w image. Seen from
/// +z with y up, a 2 x 2 block's pixels a (top-left), c (bottom-left), d (bottom-right), b (top-right) run
/// counter-clockwise, and so do any three of them in that cyclic order. Each block is visited once: from its
/// top-left point, or from its top-right point when its top-left pixel is missing (else it has < 3 points).
torch::Tensor block_triangles(const int64_t* pix, int64_t n, int64_t h, int64_t w) {
  std::vector<int32_t> tri;
  for (int64_t i = 0; i < n; ++i) {
    const int64_t p = pix[i], c = p % w;
    if (p / w + 1 >= h) continue;
    for (const int64_t q : {p, p - 1}) {  // the block's top-left pixel
      if (q == p ? c + 1 >= w : c == 0 || find_point(pix, n, q) >= 0) continue;
      int32_t v[4], m = 0;
      for (const int64_t corner : {q, q + w, q + w + 1, q + 1}) {
        const int64_t k = find_point(pix, n, corner);
        if (k >= 0) v[m++] = static_cast<int32_t>(k);
      }
      if (m >= 3) tri.insert(tri.end(), {v[0], v[1], v[2]});
      if (m == 4) tri.insert(tri.end(), {v[0], v[2], v[3]});  // the second half, split along a-d
    }
  }
  const int64_t n_t = static_cast<int64_t>(tri.size()) / 3;
  return torch::tensor(tri, torch::kInt32).reshape({n_t, 3});
}

}  // namespace

HeightField integrate_normals(const torch::Tensor& normals, const torch::Tensor& pixel_index, int64_t height,
                              int64_t width, const NormalIntegrationOptions& options) {
  check_options(options);
  TORCH_CHECK(height > 0 && width > 0, "integrate_normals: height and width must be positive, got ", height, " x ",
              width);
  const torch::Tensor pix_t = checked_pixels(pixel_index, height, width, "integrate_normals: pixel_index");
  const int64_t n = pix_t.size(0);
  const torch::Tensor nrm_t = checked_normals(normals, n);
  const int64_t* pix = pix_t.data_ptr<int64_t>();
  std::vector<Edge> edges = build_edges(pix, nrm_t.data_ptr<double>(), n, height, width, options.min_nz());
  std::vector<int64_t> row, col, li, lj;
  for (int64_t i = 0; i < n; ++i) row.push_back(pix[i] / width), col.push_back(pix[i] % width);
  for (const Edge& e : edges) li.push_back(e.i), lj.push_back(e.j);
  Multigrid mg(make_level(std::move(row), std::move(col), std::move(li), std::move(lj)));
  const Components comp(n, edges);

  HeightField field;
  field.height = height, field.width = width, field.pixel_index = pixel_index;
  std::vector<double> z(static_cast<size_t>(n), 0.0);
  const double s = options.cauchy_scale();
  for (int64_t pass = 0; pass <= options.reweight_iterations(); ++pass) {
    if (pass > 0)
      for (Edge& e : edges) e.w = 1.0 / (1.0 + std::pow(residual(e, z) / s, 2));
    mg.set_edge_weights(edges);
    bool converged = true;
    field.cg_iterations += solve(mg, right_hand_side(edges, n), z, comp, options, converged);
    if (!converged)
      TORCH_WARN("integrate_normals: conjugate gradient stopped at max_cg_iterations = ", options.max_cg_iterations(),
                 " before the relative residual reached ", options.cg_tolerance(), " (pass ", pass, ")");
  }
  double sum_sq = 0;
  std::vector<double> weight;
  weight.reserve(edges.size());
  for (const Edge& e : edges) sum_sq += std::pow(residual(e, z), 2), weight.push_back(e.w);
  field.rms_residual = edges.empty() ? 0.0 : std::sqrt(sum_sq / static_cast<double>(edges.size()));
  field.z = torch::tensor(z, torch::kFloat64);
  field.edge_weight = torch::tensor(weight, torch::kFloat64);
  return field;
}

TriangleMesh height_field_mesh(const HeightField& field, const torch::Tensor& normals) {
  const int64_t h = field.height, w = field.width;
  TORCH_CHECK(h > 0 && w > 0, "height_field_mesh: field.height and field.width must be positive, got ", h, " x ", w);
  const torch::Tensor pix_t = checked_pixels(field.pixel_index, h, w, "height_field_mesh: field.pixel_index");
  const int64_t n = pix_t.size(0);
  TORCH_CHECK(field.z.defined() && field.z.dim() == 1 && field.z.size(0) == n,
              "height_field_mesh: field.z must be [n_p] = [", n, "] (n_p from field.pixel_index), got ",
              describe(field.z));
  TORCH_CHECK(normals.defined() && normals.dim() == 2 && normals.size(0) == n && normals.size(1) == 3,
              "height_field_mesh: normals must be [n_p, 3] = [", n, ", 3] (n_p from field.pixel_index), got ",
              describe(normals));
  TORCH_CHECK(n <= std::numeric_limits<int32_t>::max(), "height_field_mesh: ", n,
              " points do not fit int32 vertex indices");
  const torch::Tensor r = torch::div(pix_t, w, "floor").to(torch::kFloat64) + 0.5;
  const torch::Tensor c = torch::remainder(pix_t, w).to(torch::kFloat64) + 0.5;
  TriangleMesh mesh;
  mesh.positions = torch::stack({c, -r, field.z.detach().cpu().to(torch::kFloat64)}, 1).to(torch::kFloat32);
  mesh.uvs = torch::stack({c / static_cast<double>(w), r / static_cast<double>(h)}, 1).to(torch::kFloat32);
  mesh.normals = normals.detach().to(torch::kCPU, torch::kFloat32, /*non_blocking=*/false, /*copy=*/true).contiguous();
  mesh.triangles = block_triangles(pix_t.data_ptr<int64_t>(), n, h, w);
  mesh.source = "height field " + std::to_string(h) + " x " + std::to_string(w);
  return mesh;
}

}  // namespace den
