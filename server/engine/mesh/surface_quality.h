#pragma once
// Measures of the surface a mesh describes, beyond the shape of each triangle: how sharply
// it bends across its edges, and whether it passes through itself. The invariant check
// (invariants.h) uses both; the offline runner reports them for the stroked region and the
// whole mesh (docs/stroke-files.md).
//
// Like invariants.h these read the OpenMesh arrays directly (no circulators), skip deleted
// elements and never change the mesh. Unlike it they assume sound links: run them on a mesh
// whose check_invariants report has no broken_links, deleted_*_referenced or
// non_triangles (every mesh the engine holds between dabs).

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <memory>
#include <utility>
#include <vector>

#include "engine/mesh/trimesh.h"

namespace sculpt::engine {

struct SurfaceOptions {
  // run the triangle-triangle intersection count (the costly part; see
  // count_intersecting_pairs); when false, SurfaceReport::intersecting_pairs stays 0
  bool check_intersections = false;
  // a live face with area below this is degenerate (model units squared); the same meaning
  // and default as InvariantOptions::min_area
  double min_area = 1e-12;
};

struct SurfaceReport {
  // interior edges considered: both faces live and non-degenerate, at least one in the set
  std::size_t interior_edges = 0;
  // of those, edges whose bend (the angle between the two faces' unit normals: 0 for a flat
  // pair, 180 for a flap folded back) exceeds 30, 60 and 90 degrees
  std::size_t bends_over_30 = 0, bends_over_60 = 0, bends_over_90 = 0;
  // live faces of the set with area below SurfaceOptions::min_area or a non-finite corner
  // (their edges are not considered)
  std::size_t degenerate_faces = 0;
  // pairs of faces that intersect, at least one in the set (count_intersecting_pairs)
  std::size_t intersecting_pairs = 0;
  bool intersections_checked = false;  // SurfaceOptions::check_intersections was set
  double max_bend_deg = 0.0;           // largest bend of the considered edges (0 if none)
};

// Counts edges by bend from the cosine of the angle between their faces' unit normals; the
// one definition of the thresholds, shared with the invariant check. A bend exceeds 30, 60
// or 90 degrees when its cosine is below cos 30, 1/2 or 0.
struct BendTally {
  std::size_t edges = 0, over_30 = 0, over_60 = 0, over_90 = 0;
  double min_cos = 1.0;

  void add(double cos_bend) {
    ++edges;
    if (cos_bend < 0.86602540378443865) ++over_30;
    if (cos_bend < 0.5) ++over_60;
    if (cos_bend < 0.0) ++over_90;
    min_cos = std::min(min_cos, cos_bend);
  }
  // the largest bend added, in degrees (0 when none was)
  double max_bend_deg() const {
    return std::acos(std::clamp(min_cos, -1.0, 1.0)) * (180.0 / 3.14159265358979323846);
  }
};

// Bend counts of the interior edges and, when opts.check_intersections, the intersecting
// face pairs, for the faces in `faces` (null: every live face of the mesh). An edge counts
// when at least one of its two faces is in the set and both are live and non-degenerate; a
// pair when at least one of its faces is in the set. Deleted, duplicate or invalid handles
// in `faces` are ignored. Bends use unit normals computed in double from the positions.
// Precondition: sound links (see the top of this file).
// Cost: bends O(F) time and a byte per face (a level-8 icosphere, 1.3M faces: about 0.08 s
// in Release on the 2-core machine of README.md); intersections as count_intersecting_pairs.
SurfaceReport measure_surface(const TriMesh& mesh, const std::vector<FaceHandle>* faces,
                              const SurfaceOptions& opts = {});

// The number of pairs of live, non-degenerate faces that intersect, with at least one face in
// `faces` (null: every live face), each pair counted once. Pairs that share an edge (two or
// three vertices) are never counted: adjacent faces touch by construction, and a flap turned
// back across its edge is the invariant check's "folded" test. Pairs that share exactly one
// vertex count only when they meet somewhere other than that vertex. Pairs that share no
// vertex count when they touch at all (closed triangles, within the tolerance below), so a
// vertex resting on another face counts. When `pairs` is given, the first `max_listed` pairs
// found are appended to it (lower handle first, in a deterministic order: by the partner's
// handle, then by tree order).
//
// The test (triangles_intersect) computes in double from the float positions. A corner
// within a small tolerance of the other triangle's plane (1e-6 of the pair's longest edge
// plus 4 float ulps of its largest coordinate, ~5e-7 on a unit sphere) counts as on it: it
// is a hit when it lies in the other triangle, and an edge with both ends that close is
// judged in the plane. So near-coplanar overlaps and touches count (conservative), and
// near-flat fans of one vertex are judged in their plane, where the test is well
// conditioned. The boxes the search compares are padded by the tolerance, so such a touch
// is always found. Checked against exact rational arithmetic on sculpted meshes (a few
// thousand pairs): no pair missed; the only extra pairs were corners within the tolerance
// of the other face.
// Precondition: sound links (see the top of this file).
// Cost: O(F log F): a bounding-volume tree over the boxes of the set's faces (median
// split), queried with the box of every live face; memory about 60 bytes per face. A
// level-8 icosphere (1.3M faces) takes about 1.7 s in Release on the 2-core machine; a
// 30,000-face set in it about 0.05 s (a pass over the faces plus the pairs near the set).
std::size_t count_intersecting_pairs(
    const TriMesh& mesh, const std::vector<FaceHandle>* faces, double min_area = 1e-12,
    std::vector<std::pair<FaceHandle, FaceHandle>>* pairs = nullptr, std::size_t max_listed = 0);

// Buffers intersecting_pairs_between reuses across calls (the triangles of `b` and a box
// tree over them), allocated at the first call. Holds nothing a result depends on: a fresh
// one gives the same pairs. One caller at a time; moving it keeps the buffers.
class PairScratch {
 public:
  PairScratch();
  ~PairScratch();
  PairScratch(PairScratch&&) noexcept;
  PairScratch& operator=(PairScratch&&) noexcept;

 private:
  friend void intersecting_pairs_between(const TriMesh&, const std::vector<FaceHandle>&,
                                         const std::vector<FaceHandle>&, PairScratch&,
                                         std::vector<std::pair<FaceHandle, FaceHandle>>&, double);
  struct Buffers;  // surface_quality.cpp
  std::unique_ptr<Buffers> buffers_;
};

// Appends to `out` every pair (f, g), f a live face of `a` and g a live face of `b`, f != g,
// that intersects by the rules of count_intersecting_pairs (faces_intersect), in the order of
// `a` and then of a box tree over `b` (deterministic for the same inputs). When `a` is
// ascending, a pair with both faces in both sets is listed once, from its lower face
// (otherwise from each side). For a local check: `b` must hold every face
// that can meet one of `a` (AdaptiveMesh::faces_in_sphere around them). Does not allocate
// once `scratch` is warm.
// Precondition: sound links (see the top of this file).
// Cost: O(|b| log |b|) for the tree plus a query per face of `a`.
void intersecting_pairs_between(const TriMesh& mesh, const std::vector<FaceHandle>& a,
                                const std::vector<FaceHandle>& b, PairScratch& scratch,
                                std::vector<std::pair<FaceHandle, FaceHandle>>& out,
                                double min_area = 1e-12);

// The pair test of count_intersecting_pairs for two faces of `mesh`: false when either is
// deleted, invalid or below `min_area`, when f == g, when their boxes (padded by the
// tolerance) are disjoint or when they share two or more vertices; otherwise the
// vertex-sharing rules above. The reference
// for an O(F^2) brute-force count. Cost: a few dozen double determinants.
bool faces_intersect(const TriMesh& mesh, FaceHandle f, FaceHandle g, double min_area = 1e-12);

// The pair test of faces_intersect with every corner v of f and g at position(v) instead of
// its position in the mesh (to ask whether two faces met before a batch of moves), without
// the box rejection. Both faces must be live.
template <class Position>
bool faces_intersect_at(const TriMesh& mesh, FaceHandle f, FaceHandle g, Position&& position,
                        double min_area = 1e-12);

// Geometric tests on triangles given by their corners (closed triangles, double precision,
// the tolerance of count_intersecting_pairs). Both triangles must be non-degenerate.
// - triangles_intersect: any common point.
// - triangles_overlap_beyond_shared_vertex: a[ia] and b[ib] are the same point (the shared
//   vertex); true when the triangles have a common point other than it.
bool triangles_intersect(const Vec3 a[3], const Vec3 b[3]);
bool triangles_overlap_beyond_shared_vertex(const Vec3 a[3], int ia, const Vec3 b[3], int ib);

template <class Position>
bool faces_intersect_at(const TriMesh& mesh, FaceHandle f, FaceHandle g, Position&& position,
                        double min_area) {
  if (f == g) return false;
  const FaceVertices vf = face_vertices(mesh, f), vg = face_vertices(mesh, g);
  Vec3 pf[3], pg[3];
  int shared = 0, sf = -1, sg = -1;
  for (int i = 0; i < 3; ++i) {
    pf[i] = position(vf.v[i]);
    pg[i] = position(vg.v[i]);
    for (int j = 0; j < 3; ++j)
      if (vf.v[i] == vg.v[j]) {
        ++shared;
        sf = i;
        sg = j;
      }
  }
  if (shared >= 2) return false;
  const auto usable = [min_area](const Vec3 p[3]) {
    for (int k = 0; k < 3; ++k)
      if (!std::isfinite(p[k][0]) || !std::isfinite(p[k][1]) || !std::isfinite(p[k][2]))
        return false;
    const OpenMesh::Vec3d a(p[0][0], p[0][1], p[0][2]), b(p[1][0], p[1][1], p[1][2]),
        c(p[2][0], p[2][1], p[2][2]);
    return 0.5 * OpenMesh::cross(b - a, c - a).norm() >= min_area;
  };
  if (!usable(pf) || !usable(pg)) return false;
  return shared == 1 ? triangles_overlap_beyond_shared_vertex(pf, sf, pg, sg)
                     : triangles_intersect(pf, pg);
}

}  // namespace sculpt::engine
