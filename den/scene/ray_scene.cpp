// Embree 3 ray queries: one device and one static, robust triangle scene per RayScene; rays go to Embree in
// packets of 16 (rtcOccluded16 / rtcIntersect16), the packets spread over at::parallel_for.
#include <den/scene/ray_scene.h>

#include <den/util/checks.h>

#include <ATen/Parallel.h>
#include <embree3/rtcore.h>

#include <atomic>
#include <cmath>
#include <limits>
#include <string>

namespace den {
namespace {

constexpr int kPacket = 16;
constexpr int64_t kBlockPackets = 16;  // packets a thread takes at a time (256 rays)

// Embree's last error message on this thread (set by the device's error callback).
thread_local std::string embree_message;

void on_embree_error(void*, RTCError code, const char* message) {
  embree_message = "Embree error " + std::to_string(static_cast<int>(code)) + ": " + (message ? message : "");
}

void check_device(RTCDevice device, const char* step) {
  const RTCError code = device ? rtcGetDeviceError(device) : RTC_ERROR_UNKNOWN;
  TORCH_CHECK(device && code == RTC_ERROR_NONE, "RayScene: ", step, " failed: ",
              embree_message.empty() ? "Embree error " + std::to_string(static_cast<int>(code)) : embree_message);
}

// A [k, 3] (or [k] when cols == 0) float32 CPU tensor, as a contiguous tensor.
torch::Tensor checked(const torch::Tensor& t, const char* fn, const char* name, int64_t k, int64_t cols) {
  TORCH_CHECK(t.defined(), "RayScene::", fn, ": ", name, " is undefined");
  const bool shape = cols ? (t.dim() == 2 && t.size(1) == cols) : t.dim() == 1;
  TORCH_CHECK(shape && (k < 0 || t.size(0) == k), "RayScene::", fn, ": ", name, " must be ",
              cols ? "[k, " + std::to_string(cols) + "]" : std::string("[k]"),
              k >= 0 ? " with k = " + std::to_string(k) : std::string(), ", got ", shape_string(t));
  TORCH_CHECK(t.scalar_type() == torch::kFloat32, "RayScene::", fn, ": ", name, " must be float32, got ",
              t.scalar_type());
  TORCH_CHECK(t.device().is_cpu(), "RayScene::", fn, ": ", name, " must be on the CPU, got ", t.device());
  return t.contiguous();
}

// One ray, as a generator makes it: origin o + t d, t in (t_near, t_far).
struct Ray {
  float o[3], d[3], t_far;
};

// Finite, and within the magnitude Embree accepts (its ray validity test, asserted in Debian's build).
bool finite3(const float* v) {
  constexpr float kLarge = 1e18f;
  return std::abs(v[0]) <= kLarge && std::abs(v[1]) <= kLarge && std::abs(v[2]) <= kLarge;
}

// Rays read from origins, directions [k, 3] and t_far [k] (or +inf when t_far is null).
struct SegmentRays {
  const float *o, *d, *t_far;
  bool operator()(int64_t i, Ray& r) const {
    std::copy(o + 3 * i, o + 3 * i + 3, r.o);
    std::copy(d + 3 * i, d + 3 * i + 3, r.d);
    r.t_far = t_far ? t_far[i] : std::numeric_limits<float>::infinity();
    return finite3(r.o) && finite3(r.d) && !std::isnan(r.t_far);
  }
};

// From a surface point p with normal n: the origin offset by eps along +-n, towards the side the unit direction
// d points to.
void offset_origin(const float* p, const float* n, const float* d, float eps, Ray& r) {
  const float side = d[0] * n[0] + d[1] * n[1] + d[2] * n[2] < 0 ? -eps : eps;
  for (int k = 0; k < 3; ++k) r.o[k] = p[k] + side * n[k];
}

// Segments from surface points p (normals n) to targets q, [k, 3] each, stopping eps short of q.
struct PointRays {
  const float *p, *n, *q;
  float eps;
  bool operator()(int64_t i, Ray& r) const {
    const float* pi = p + 3 * i;
    const float* qi = q + 3 * i;
    const float towards[3] = {qi[0] - pi[0], qi[1] - pi[1], qi[2] - pi[2]};
    offset_origin(pi, n + 3 * i, towards, eps, r);
    for (int k = 0; k < 3; ++k) r.d[k] = qi[k] - r.o[k];
    const float dist = std::sqrt(r.d[0] * r.d[0] + r.d[1] * r.d[1] + r.d[2] * r.d[2]);
    for (float& c : r.d) c = dist > 0 ? c / dist : 0.0f;
    r.t_far = std::max(0.0f, dist - eps);
    return finite3(pi) && finite3(qi) && finite3(n + 3 * i);
  }
};

// Rays from surface points p (normals n) along directions d ([k, 3], or one [1, 3] when d_stride is 0).
struct DirectionRays {
  const float *p, *n, *d;
  int64_t d_stride;
  float eps;
  bool operator()(int64_t i, Ray& r) const {
    const float* di = d + d_stride * i;
    const float len = std::sqrt(di[0] * di[0] + di[1] * di[1] + di[2] * di[2]);
    for (int k = 0; k < 3; ++k) r.d[k] = len > 0 ? di[k] / len : 0.0f;
    offset_origin(p + 3 * i, n + 3 * i, r.d, eps, r);
    r.t_far = std::numeric_limits<float>::infinity();
    return finite3(p + 3 * i) && finite3(n + 3 * i) && finite3(di);
  }
};

// Fill lanes [0, n) of a packet with rays first .. first + n - 1 of `gen`; the other lanes, and rays with
// non-finite inputs, are invalid. Returns whether every ray's inputs were finite.
template <class Ray16, class Gen>
bool fill_packet(Ray16& ray, int* valid, const Gen& gen, float t_near, int64_t first, int n) {
  bool finite = true;
  for (int j = 0; j < kPacket; ++j) {
    Ray r{{0, 0, 0}, {0, 0, 1}, 0};
    bool ok = j < n && gen(first + j, r);
    if (j < n && !ok) finite = false, r = Ray{{0, 0, 0}, {0, 0, 1}, 0};  // Embree must not see NaN
    valid[j] = ok ? -1 : 0;
    ray.org_x[j] = r.o[0], ray.org_y[j] = r.o[1], ray.org_z[j] = r.o[2];
    ray.dir_x[j] = r.d[0], ray.dir_y[j] = r.d[1], ray.dir_z[j] = r.d[2];
    ray.tnear[j] = t_near;
    ray.tfar[j] = r.t_far;
    ray.time[j] = 0.0f;
    ray.mask[j] = 0xFFFFFFFFu;
    ray.id[j] = static_cast<unsigned>(j);
    ray.flags[j] = 0;
  }
  return finite;
}

// Run body(first_ray, n_rays_in_packet) for every packet of k rays, on at::get_num_threads() threads; body
// returns false for non-finite input, reported by the return value. The threads take blocks of packets from a
// shared counter, so a thread whose core is busy with something else does not hold the others up.
template <class Body>
bool for_each_packet(int64_t k, const Body& body) {
  const int64_t n_packets = (k + kPacket - 1) / kPacket;
  const int64_t n_blocks = (n_packets + kBlockPackets - 1) / kBlockPackets;
  std::atomic<int64_t> next{0};
  std::atomic<bool> finite{true};
  const int64_t n_workers = std::min<int64_t>(std::max(1, at::get_num_threads()), n_blocks);
  at::parallel_for(0, n_workers, 1, [&](int64_t, int64_t) {
    bool ok = true;
    for (int64_t b = next++; b < n_blocks; b = next++)
      for (int64_t p = b * kBlockPackets; p < std::min(n_packets, (b + 1) * kBlockPackets); ++p) {
        const int64_t first = p * kPacket;
        ok = body(first, static_cast<int>(std::min<int64_t>(kPacket, k - first))) && ok;
      }
    if (!ok) finite = false;
  });
  return finite;
}

// Occlusion of the k rays of `gen`: [k] bool, true where blocked (or where not blocked when `visible`).
template <class Gen>
torch::Tensor occlusion(RTCScene scene, int64_t k, const Gen& gen, float t_near, bool visible, const char* fn,
                        const char* inputs) {
  auto out = torch::empty({k}, torch::kBool);
  bool* result = out.data_ptr<bool>();
  const bool finite = for_each_packet(k, [&](int64_t first, int n) {
    RTCRay16 ray;
    alignas(64) int valid[kPacket];
    const bool ok = fill_packet(ray, valid, gen, t_near, first, n);
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    rtcOccluded16(valid, scene, &context, &ray);
    for (int j = 0; j < n; ++j)
      result[first + j] = (ray.tfar[j] == -std::numeric_limits<float>::infinity()) != visible;
    return ok;
  });
  TORCH_CHECK(finite, "RayScene::", fn, ": ", inputs, " have NaN or Inf values");
  return out;
}

void check_t_near(float t_near, const char* fn) {
  TORCH_CHECK(std::isfinite(t_near) && t_near >= 0, "RayScene::", fn, ": t_near must be finite and >= 0, got ",
              t_near);
}

void check_offset(double offset, const char* fn) {
  TORCH_CHECK(std::isfinite(offset) && offset >= 0, "RayScene::", fn, ": offset must be finite and >= 0, got ",
              offset);
}

}  // namespace

struct RayScene::Impl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  double scale = 1.0;

  ~Impl() {
    if (scene) rtcReleaseScene(scene);
    if (device) rtcReleaseDevice(device);
  }
};

RayScene::RayScene(const TriangleMesh& mesh) : impl_(std::make_unique<Impl>()) {
  TORCH_CHECK(mesh.positions.defined() && mesh.positions.dim() == 2 && mesh.positions.size(1) == 3,
              "RayScene: mesh.positions must be [n_v, 3], got ",
              mesh.positions.defined() ? shape_string(mesh.positions) : std::string("undefined"));
  TORCH_CHECK(mesh.triangles.defined() && mesh.triangles.dim() == 2 && mesh.triangles.size(1) == 3,
              "RayScene: mesh.triangles must be [n_t, 3], got ",
              mesh.triangles.defined() ? shape_string(mesh.triangles) : std::string("undefined"));
  const auto pos = mesh.positions.to(torch::kFloat32).contiguous();
  const auto tri = mesh.triangles.to(torch::kInt64).contiguous();
  const int64_t n_v = pos.size(0), n_t = tri.size(0);
  TORCH_CHECK(torch::isfinite(pos).all().item<bool>(), "RayScene: mesh.positions has NaN or Inf values");
  if (n_t > 0)
    TORCH_CHECK(tri.min().item<int64_t>() >= 0 && tri.max().item<int64_t>() < n_v,
                "RayScene: mesh.triangles has vertex indices outside [0, ", n_v, ")");
  if (n_v > 0) impl_->scale = (std::get<0>(pos.max(0)) - std::get<0>(pos.min(0))).norm().item<double>();
  if (!(impl_->scale > 0)) impl_->scale = 1.0;

  embree_message.clear();
  const std::string config = "threads=" + std::to_string(std::max(1, at::get_num_threads()));
  impl_->device = rtcNewDevice(config.c_str());
  check_device(impl_->device, "rtcNewDevice");
  rtcSetDeviceErrorFunction(impl_->device, &on_embree_error, nullptr);
  impl_->scene = rtcNewScene(impl_->device);
  rtcSetSceneFlags(impl_->scene, RTC_SCENE_FLAG_ROBUST);
  rtcSetSceneBuildQuality(impl_->scene, RTC_BUILD_QUALITY_HIGH);
  if (n_t > 0) {
    RTCGeometry geom = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
    auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                          3 * sizeof(float), static_cast<size_t>(n_v)));
    auto* f = static_cast<unsigned*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                             3 * sizeof(unsigned), static_cast<size_t>(n_t)));
    if (!v || !f) rtcReleaseGeometry(geom);
    check_device(impl_->device, "rtcSetNewGeometryBuffer");
    std::copy(pos.data_ptr<float>(), pos.data_ptr<float>() + 3 * n_v, v);
    const int64_t* t = tri.data_ptr<int64_t>();
    for (int64_t i = 0; i < 3 * n_t; ++i) f[i] = static_cast<unsigned>(t[i]);
    rtcCommitGeometry(geom);
    rtcAttachGeometry(impl_->scene, geom);
    rtcReleaseGeometry(geom);
  }
  rtcCommitScene(impl_->scene);
  check_device(impl_->device, "building the scene");
}

RayScene::~RayScene() = default;
RayScene::RayScene(RayScene&&) noexcept = default;
RayScene& RayScene::operator=(RayScene&&) noexcept = default;

double RayScene::scale() const {
  TORCH_CHECK(impl_, "RayScene: used after being moved from");
  return impl_->scale;
}

torch::Tensor RayScene::occluded(const torch::Tensor& origins, const torch::Tensor& directions,
                                 const torch::Tensor& t_far, float t_near) const {
  TORCH_CHECK(impl_, "RayScene::occluded: used after being moved from");
  const auto o = checked(origins, "occluded", "origins", -1, 3);
  const int64_t k = o.size(0);
  const auto d = checked(directions, "occluded", "directions", k, 3);
  const auto tf = checked(t_far, "occluded", "t_far", k, 0);
  check_t_near(t_near, "occluded");
  const SegmentRays gen{o.data_ptr<float>(), d.data_ptr<float>(), tf.data_ptr<float>()};
  return occlusion(impl_->scene, k, gen, t_near, false, "occluded", "origins, directions or t_far (NaN)");
}

RayHits RayScene::intersect(const torch::Tensor& origins, const torch::Tensor& directions, float t_near) const {
  TORCH_CHECK(impl_, "RayScene::intersect: used after being moved from");
  const auto o = checked(origins, "intersect", "origins", -1, 3);
  const int64_t k = o.size(0);
  const auto d = checked(directions, "intersect", "directions", k, 3);
  check_t_near(t_near, "intersect");
  RayHits hits;
  hits.hit = torch::zeros({k}, torch::kBool);
  hits.t = torch::full({k}, std::numeric_limits<float>::infinity(), torch::kFloat32);
  hits.triangle = torch::full({k}, -1, torch::kInt64);
  hits.barycentric = torch::zeros({k, 3}, torch::kFloat32);
  const SegmentRays gen{o.data_ptr<float>(), d.data_ptr<float>(), nullptr};
  bool* hit = hits.hit.data_ptr<bool>();
  float* t = hits.t.data_ptr<float>();
  int64_t* triangle = hits.triangle.data_ptr<int64_t>();
  float* bary = hits.barycentric.data_ptr<float>();
  RTCScene scene = impl_->scene;
  const bool finite = for_each_packet(k, [&](int64_t first, int n) {
    RTCRayHit16 rh;
    alignas(64) int valid[kPacket];
    const bool ok = fill_packet(rh.ray, valid, gen, t_near, first, n);
    for (int j = 0; j < kPacket; ++j) rh.hit.geomID[j] = rh.hit.primID[j] = RTC_INVALID_GEOMETRY_ID;
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    rtcIntersect16(valid, scene, &context, &rh);
    for (int j = 0; j < n; ++j) {
      if (rh.hit.geomID[j] == RTC_INVALID_GEOMETRY_ID) continue;
      const int64_t i = first + j;
      const float u = rh.hit.u[j], v = rh.hit.v[j];
      hit[i] = true;
      t[i] = rh.ray.tfar[j];
      triangle[i] = rh.hit.primID[j];
      bary[3 * i] = 1.0f - u - v, bary[3 * i + 1] = u, bary[3 * i + 2] = v;
    }
    return ok;
  });
  TORCH_CHECK(finite, "RayScene::intersect: origins or directions have NaN or Inf values");
  return hits;
}

torch::Tensor RayScene::visible_points(const torch::Tensor& points, const torch::Tensor& normals,
                                       const torch::Tensor& targets, double offset) const {
  TORCH_CHECK(impl_, "RayScene::visible_points: used after being moved from");
  const auto p = checked(points, "visible_points", "points", -1, 3);
  const auto n = checked(normals, "visible_points", "normals", p.size(0), 3);
  const auto q = checked(targets, "visible_points", "targets", p.size(0), 3);
  check_offset(offset, "visible_points");
  const PointRays gen{p.data_ptr<float>(), n.data_ptr<float>(), q.data_ptr<float>(),
                      static_cast<float>(offset * impl_->scale)};
  return occlusion(impl_->scene, p.size(0), gen, 0.0f, true, "visible_points", "points, normals or targets");
}

torch::Tensor RayScene::visible_directions(const torch::Tensor& points, const torch::Tensor& normals,
                                           const torch::Tensor& directions, double offset) const {
  TORCH_CHECK(impl_, "RayScene::visible_directions: used after being moved from");
  const auto p = checked(points, "visible_directions", "points", -1, 3);
  const auto n = checked(normals, "visible_directions", "normals", p.size(0), 3);
  const bool one = directions.defined() && directions.dim() == 2 && directions.size(0) == 1;
  const auto d = checked(directions, "visible_directions", "directions", one ? 1 : p.size(0), 3);
  check_offset(offset, "visible_directions");
  const DirectionRays gen{p.data_ptr<float>(), n.data_ptr<float>(), d.data_ptr<float>(), one ? 0 : 3,
                          static_cast<float>(offset * impl_->scale)};
  return occlusion(impl_->scene, p.size(0), gen, 0.0f, true, "visible_directions", "points, normals or directions");
}

}  // namespace den
