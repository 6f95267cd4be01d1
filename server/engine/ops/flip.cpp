#include "engine/ops/flip.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "engine/mesh/geometry.h"

namespace sculpt::engine {

namespace {

int target_valence(const TriMesh& m, VertexHandle v) { return m.is_boundary(v) ? 4 : 6; }

// The two triangles an edge flip would create must face the way the old pair does and
// must not be worse shaped than the old pair or than kMinAngle (no slivers, no collinear
// triangles, which an absolute area test misses in float).
const float kMinAngleCosine = std::cos(25.0f * static_cast<float>(M_PI) / 180.0f);

bool flip_keeps_shape(const AdaptiveMesh& mesh, HalfedgeHandle h, float min_dot) {
  const TriMesh& m = mesh.mesh();
  const HalfedgeHandle o = m.opposite_halfedge_handle(h);
  const Vec3 a = m.point(m.to_vertex_handle(h)), b = m.point(m.to_vertex_handle(o));
  const Vec3 c = m.point(m.to_vertex_handle(m.next_halfedge_handle(h)));
  const Vec3 d = m.point(m.to_vertex_handle(m.next_halfedge_handle(o)));
  // old faces (b, a, c) and (a, b, d); OpenMesh's flip makes (c, d, a) and (d, c, b)
  const Vec3 o1 = area_vector(b, a, c), o2 = area_vector(a, b, d);
  const Vec3 n1 = area_vector(c, d, a), n2 = area_vector(d, c, b);
  const float lo1 = o1.norm(), lo2 = o2.norm(), l1 = n1.norm(), l2 = n2.norm();
  if (lo1 <= 0.0f || lo2 <= 0.0f || l1 <= 0.0f || l2 <= 0.0f) return false;
  // each new face agrees with each old face
  for (const auto& [n, l] : {std::pair{n1, l1}, std::pair{n2, l2}})
    for (const auto& [old_n, old_l] : {std::pair{o1, lo1}, std::pair{o2, lo2}})
      if (OpenMesh::dot(n, old_n) < min_dot * l * old_l) return false;
  // nor fold against the faces around the quad
  if (!mesh.flip_keeps_surface(m.edge_handle(h))) return false;
  // (cosines of smallest angles: larger means sharper)
  const float old_cos = std::max(min_angle_cosine(b, a, c), min_angle_cosine(a, b, d));
  const float new_cos = std::max(min_angle_cosine(c, d, a), min_angle_cosine(d, c, b));
  return new_cos <= std::max(old_cos, kMinAngleCosine);
}

// One value per mesh element (by handle index), computed at most once per flip round: the
// stamps tell which slots this round filled, so nothing is cleared between rounds.
template <class Value>
class PassCache {
 public:
  PassCache(PassStamps& known, std::vector<Value>& values, std::size_t elements)
      : known_(known), values_(values) {
    known_.begin_pass(elements);
    if (values_.size() < elements) values_.resize(elements * 2);
  }
  template <class Compute>
  Value& get(int index, Compute&& compute) {
    const auto i = static_cast<std::size_t>(index);
    if (!known_.is_set(i)) {
      known_.set(i);
      values_[i] = compute();
    }
    return values_[i];
  }
  void forget(int index) { known_.unset(static_cast<std::size_t>(index)); }

 private:
  PassStamps& known_;
  std::vector<Value>& values_;
};

// Cosine of the smallest angle of each face (a face is seen from each of its three edges);
// a flipped face's entry is dropped.
class ShapeCache {
 public:
  ShapeCache(const TriMesh& m, FlipScratch& scratch)
      : m_(m), cache_(scratch.shape_known, scratch.min_angle_cosines, m.n_faces()) {}
  float min_angle_cosine_of(FaceHandle f) {
    return cache_.get(f.idx(), [&] {
      const FaceVertices v = face_vertices(m_, f);
      return min_angle_cosine(m_.point(v.v[0]), m_.point(v.v[1]), m_.point(v.v[2]));
    });
  }
  void forget(FaceHandle f) { cache_.forget(f.idx()); }

 private:
  const TriMesh& m_;
  PassCache<float> cache_;
};

// Vertex valences, kept exact across the pass's flips (a flip of edge (a, b) with opposite
// corners c, d takes one from a and b and gives one to c and d): each candidate edge needs
// four, and counting one is a walk around the vertex.
class ValenceCache {
 public:
  ValenceCache(const TriMesh& m, FlipScratch& scratch)
      : m_(m), cache_(scratch.valence_known, scratch.valences, m.n_vertices()) {}
  int& of(VertexHandle v) {
    return cache_.get(v.idx(), [&] { return valence(m_, v); });
  }
  // After a flip: `v` lost (-1) or gained (+1) an edge.
  void add(VertexHandle v, int d) { of(v) += d; }

 private:
  const TriMesh& m_;
  PassCache<int> cache_;
};

// The pair's smallest angle is below 25 degrees and the flip raises it by a margin (a
// cosine 0.01 lower, about two degrees there).
bool opens_sliver(const TriMesh& m, HalfedgeHandle h, ShapeCache& shapes) {
  const HalfedgeHandle o = m.opposite_halfedge_handle(h);
  const float old_cos = std::max(shapes.min_angle_cosine_of(m.face_handle(h)),
                                 shapes.min_angle_cosine_of(m.face_handle(o)));
  if (old_cos <= kMinAngleCosine) return false;
  const Vec3 a = m.point(m.to_vertex_handle(h)), b = m.point(m.to_vertex_handle(o));
  const Vec3 c = m.point(m.to_vertex_handle(m.next_halfedge_handle(h)));
  const Vec3 d = m.point(m.to_vertex_handle(m.next_halfedge_handle(o)));
  const float new_cos = std::max(min_angle_cosine(c, d, a), min_angle_cosine(d, c, b));
  return new_cos < old_cos - 0.01f;
}

}  // namespace

FlipStats flip_edges(AdaptiveMesh& mesh, const FaceSet& domain, float detail,
                     const FlipOptions& options, FlipScratch& scratch) {
  const TriMesh& m = mesh.mesh();
  const float threshold = incircle_threshold(detail);
  FlipStats stats;
  std::vector<EdgeHandle>& edges = scratch.edges;
  for (int round = 0; round < options.rounds; ++round) {
    edges.clear();
    const std::uint32_t seen = mesh.new_mark();
    for (FaceHandle f : domain.faces) {
      if (m.status(f).deleted()) continue;
      for (auto h : face_halfedges(m, f)) {
        const EdgeHandle e = m.edge_handle(h);
        if (mesh.edge_marked(e, seen)) continue;
        mesh.set_edge_mark(e, seen);
        const FaceHandle g = m.opposite_face_handle(h);
        if (g.is_valid() && domain.contains(mesh, g)) edges.push_back(e);
      }
    }
    // note: domain order is deterministic, so the edges need no sort
    std::size_t flipped = 0;
    ShapeCache shapes(m, scratch);
    ValenceCache valences(m, scratch);
    for (EdgeHandle e : edges) {
      if (m.status(e).deleted() || m.is_boundary(e)) continue;
      const HalfedgeHandle h = m.halfedge_handle(e, 0), o = m.halfedge_handle(e, 1);
      const VertexHandle a = m.to_vertex_handle(h), b = m.to_vertex_handle(o);
      const VertexHandle c = m.to_vertex_handle(m.next_halfedge_handle(h));
      const VertexHandle d = m.to_vertex_handle(m.next_halfedge_handle(o));
      const int val_a = valences.of(a), val_b = valences.of(b);
      const int val_c = valences.of(c), val_d = valences.of(d);
      const int va = val_a - target_valence(m, a), vb = val_b - target_valence(m, b);
      const int vc = val_c - target_valence(m, c), vd = val_d - target_valence(m, d);
      const int before = va * va + vb * vb + vc * vc + vd * vd;
      const int after =
          (va - 1) * (va - 1) + (vb - 1) * (vb - 1) + (vc + 1) * (vc + 1) + (vd + 1) * (vd + 1);
      // valence-equalizing flips, and Delaunay-like flips that open up a sliver without
      // making a pole or a valence below 4
      if (after >= before) {
        if (val_c + 1 > 8 || val_d + 1 > 8 || val_a - 1 < 4 || val_b - 1 < 4) continue;
        if (!opens_sliver(m, h, shapes)) continue;
      }
      if (!flip_keeps_shape(mesh, h, options.min_normal_dot)) continue;
      if (incircle_radius(m.point(c), m.point(d), m.point(a)) > threshold ||
          incircle_radius(m.point(d), m.point(c), m.point(b)) > threshold)
        continue;
      if (!mesh.flip_edge(e)) continue;
      ++flipped;
      valences.add(a, -1);
      valences.add(b, -1);
      valences.add(c, +1);
      valences.add(d, +1);
      shapes.forget(m.face_handle(h));
      shapes.forget(m.face_handle(o));
    }
    stats.edges_flipped += flipped;
    if (flipped == 0) break;
  }
  return stats;
}

FlipStats flip_edges(AdaptiveMesh& mesh, const FaceSet& domain, float detail,
                     const FlipOptions& options) {
  FlipScratch scratch;
  return flip_edges(mesh, domain, detail, options, scratch);
}

}  // namespace sculpt::engine
