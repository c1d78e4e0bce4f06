#pragma once
// Ray queries against a triangle mesh with Embree 3 (Debian's libembree-dev): occlusion (shadow) rays for the
// visibility of docs/design.md 9, and closest hits for rendering synthetic captures. Queries run in packets of 16
// across at::get_num_threads() threads.
#include <den/scene/mesh.h>

#include <memory>

namespace den {

/// Closest hits of a batch of rays.
struct RayHits {
  torch::Tensor hit;          ///< [k] bool
  torch::Tensor t;            ///< [k] float32 distance along the (unit) direction; +inf where no hit
  torch::Tensor triangle;     ///< [k] int64, -1 where no hit
  torch::Tensor barycentric;  ///< [k, 3] float32 weights of the triangle's vertices (0 where no hit)
};

class RayScene {
 public:
  /// Build a static Embree scene of `mesh` (kept by reference-free copy: the mesh may go away).
  explicit RayScene(const TriangleMesh& mesh);
  ~RayScene();
  RayScene(RayScene&&) noexcept;
  RayScene& operator=(RayScene&&) noexcept;
  RayScene(const RayScene&) = delete;
  RayScene& operator=(const RayScene&) = delete;

  /// Length of the bounding box's diagonal: sets the self-intersection offset (1e-4 of it by default).
  double scale() const;

  /// Whether any triangle crosses the segment origin + t dir, t in (t_near, t_far[k]).
  /// origins, directions [k, 3] float32 (directions unit), t_far [k] float32 (inf for directional rays).
  /// Returns [k] bool.
  torch::Tensor occluded(const torch::Tensor& origins, const torch::Tensor& directions,
                         const torch::Tensor& t_far, float t_near = 0.0f) const;

  /// Whether surface points [k, 3] (with unit normals [k, 3], used to offset the ray origin against
  /// self-intersection by offset * scale()) see the points `targets` [k, 3]: false where the segment is blocked
  /// (the target's own surface at the far end does not count: the ray stops offset * scale() short).
  torch::Tensor visible_points(const torch::Tensor& points, const torch::Tensor& normals,
                               const torch::Tensor& targets, double offset = 1e-4) const;
  /// The same towards directions [k, 3] (or one [1, 3] for all; normalised here): directional lights.
  /// Every query throws c10::Error naming the argument for a wrong shape, a dtype other than float32, a non-CPU
  /// tensor, or NaN / Inf inputs (t_far may be +inf).
  torch::Tensor visible_directions(const torch::Tensor& points, const torch::Tensor& normals,
                                   const torch::Tensor& directions, double offset = 1e-4) const;

  /// Closest hits of rays origins + t dir, t > t_near ([k, 3] float32 each).
  RayHits intersect(const torch::Tensor& origins, const torch::Tensor& directions, float t_near = 0.0f) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace den
