#pragma once
// UVs outside the unit square (glTF samplers repeat by default: DamagedHelmet's v runs over [1, 2]) brought into
// the tile that the UV atlas rasterises, one triangle at a time, so that den synth's ground-truth map and its
// renders see the same texel for every surface point.
#include <den/scene/mesh.h>

namespace den {

/// `mesh` with each triangle's UVs shifted by the integer vector floor(centroid uv), which puts its centroid in
/// [0, 1)^2 and keeps the triangle whole (a triangle straddling an integer line keeps a corner outside: the
/// layout wraps that part, the atlas does not cover it). The shift differs between triangles, so shifted meshes
/// have unshared vertices: 3 per triangle (positions, normals and triangles otherwise as given; geometry
/// unchanged). Returns `mesh` itself when no triangle needs a shift.
TriangleMesh wrap_uvs_per_triangle(const TriangleMesh& mesh);

}  // namespace den
