#include "engine/ops/flip.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "engine/mesh/geometry.h"

namespace sculpt::engine {

namespace {

int target_valence(const TriMesh& m, VertexHandle v) { return m.is_boundary(v) ? 4 : 6; }

const float kMinAngleCosine = std::cos(25.0f * static_cast<float>(M_PI) / 180.0f);

// The two triangles an edge flip would create are not degenerate, each agrees with each
// old face and they fold against none of the faces around the quad.
bool flip_keeps_shape_loosely(const AdaptiveMesh& mesh, HalfedgeHandle h, float min_dot) {
  const TriMesh& m = mesh.mesh();
  const HalfedgeHandle o = m.opposite_halfedge_handle(h);
  const Vec3 a = m.point(m.to_vertex_handle(h)), b = m.point(m.to_vertex_handle(o));
  const Vec3 c = m.point(m.to_vertex_handle(m.next_halfedge_handle(h)));
  const Vec3 d = m.point(m.to_vertex_handle(m.next_halfedge_handle(o)));
  const Vec3 o1 = area_vector(b, a, c), o2 = area_vector(a, b, d);
  const Vec3 n1 = area_vector(c, d, a), n2 = area_vector(d, c, b);
  const float lo1 = o1.norm(), lo2 = o2.norm(), l1 = n1.norm(), l2 = n2.norm();
  if (lo1 <= 0.0f || lo2 <= 0.0f || l1 <= 0.0f || l2 <= 0.0f) return false;
  for (const auto& [n, l] : {std::pair{n1, l1}, std::pair{n2, l2}})
    for (const auto& [old_n, old_l] : {std::pair{o1, lo1}, std::pair{o2, lo2}})
      if (OpenMesh::dot(n, old_n) < min_dot * l * old_l) return false;
  return mesh.flip_keeps_surface(m.edge_handle(h));
}

// ... and are not worse shaped than the old pair or than kMinAngle (no slivers, no collinear
// triangles, which an absolute area test misses in float).
bool flip_keeps_shape(const AdaptiveMesh& mesh, HalfedgeHandle h, float min_dot) {
  if (!flip_keeps_shape_loosely(mesh, h, min_dot)) return false;
  const TriMesh& m = mesh.mesh();
  const HalfedgeHandle o = m.opposite_halfedge_handle(h);
  const Vec3 a = m.point(m.to_vertex_handle(h)), b = m.point(m.to_vertex_handle(o));
  const Vec3 c = m.point(m.to_vertex_handle(m.next_halfedge_handle(h)));
  const Vec3 d = m.point(m.to_vertex_handle(m.next_halfedge_handle(o)));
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

constexpr float kFlatCosine = 0.94f;  // 20 degrees
constexpr float kPleatCosine = 0.5f;  // 60 degrees

// Whether the two faces of `h`'s edge bend less than the angle of `cosine`.
bool bends_under(const TriMesh& m, HalfedgeHandle h, float cosine) {
  const HalfedgeHandle o = m.opposite_halfedge_handle(h);
  const Vec3 a = m.point(m.to_vertex_handle(h)), b = m.point(m.to_vertex_handle(o));
  const Vec3 c = m.point(m.to_vertex_handle(m.next_halfedge_handle(h)));
  const Vec3 d = m.point(m.to_vertex_handle(m.next_halfedge_handle(o)));
  const Vec3 n1 = area_vector(b, a, c), n2 = area_vector(a, b, d);
  return OpenMesh::dot(n1, n2) >= cosine * n1.norm() * n2.norm();
}

// Whether either face of edge `e` intersects the surface around it.
bool crosses_surface(const AdaptiveMesh& mesh, EdgeHandle e, FlipScratch& scratch) {
  const TriMesh& m = mesh.mesh();
  scratch.pair_faces.clear();
  scratch.pair_faces.push_back(m.face_handle(m.halfedge_handle(e, 0)));
  scratch.pair_faces.push_back(m.face_handle(m.halfedge_handle(e, 1)));
  std::sort(scratch.pair_faces.begin(), scratch.pair_faces.end());
  crossing_pairs(mesh, scratch.pair_faces, scratch.crossing, scratch.crossed);
  return !scratch.crossed.empty();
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
    // note: only a domain that bends sharply somewhere (a groove's walls, a pinched fold) can
    // bring a flat pair near another sheet; a smooth one checks only the coarse flips
    bool pleated = false;
    const std::uint32_t seen = mesh.new_mark();
    for (FaceHandle f : domain.faces) {
      if (m.status(f).deleted()) continue;
      for (auto h : face_halfedges(m, f)) {
        const EdgeHandle e = m.edge_handle(h);
        if (mesh.edge_marked(e, seen)) continue;
        mesh.set_edge_mark(e, seen);
        const FaceHandle g = m.opposite_face_handle(h);
        if (!g.is_valid() || !domain.contains(mesh, g)) continue;
        edges.push_back(e);
        if (!pleated) pleated = !bends_under(m, h, kPleatCosine);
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
      // the level of detail stays met: no new face exceeds the detail, or where the pair
      // already does (coarse faces the closure fanned around a pole), the larger of the two
      const float new_size = std::max(incircle_radius(m.point(c), m.point(d), m.point(a)),
                                      incircle_radius(m.point(d), m.point(c), m.point(b)));
      const bool coarse = new_size > threshold;
      if (coarse && (new_size > std::max(incircle_radius(m.point(b), m.point(a), m.point(c)),
                                         incircle_radius(m.point(a), m.point(b), m.point(d))) ||
                     // a coarse pair across a hard edge (a cube's) keeps its diagonal, or
                     // the flip would cut the corner off
                     !bends_under(m, h, kFlatCosine)))
        continue;
      if (!mesh.flip_edge(e)) continue;
      if ((coarse || pleated) && crosses_surface(mesh, e, scratch)) {
        // the new diagonal reaches another sheet of the surface (a deep groove's far wall,
        // a pinched fold): put it back
        mesh.flip_edge(e);
        continue;
      }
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

namespace {

// Flips `e` if the two new faces are not degenerate, agree with the old pair and cross
// neither the faces around the quad nor the surface near it.
bool flip_if_surface_kept(AdaptiveMesh& mesh, EdgeHandle e, FlipScratch& scratch) {
  const TriMesh& m = mesh.mesh();
  if (m.is_boundary(e)) return false;
  constexpr float kAgree = 0.94f;  // 20 degrees: the hand-over must not bend the surface
  if (!flip_keeps_shape_loosely(mesh, m.halfedge_handle(e, 0), kAgree)) return false;
  if (!mesh.flip_edge(e)) return false;
  if (!crosses_surface(mesh, e, scratch)) return true;
  mesh.flip_edge(e);
  return false;
}

// The halfedge p -> q, or an invalid handle.
HalfedgeHandle halfedge_between(const TriMesh& m, VertexHandle p, VertexHandle q) {
  for (const HalfedgeHandle h : outgoing(m, p))
    if (m.to_vertex_handle(h) == q) return h;
  return HalfedgeHandle();
}

}  // namespace

FlipStats split_poles(AdaptiveMesh& mesh, FaceSet& domain, int max_valence, FlipScratch& scratch) {
  const TriMesh& m = mesh.mesh();
  FlipStats stats;
  std::vector<VertexHandle>& poles = scratch.poles;
  poles.clear();
  const std::uint32_t seen = mesh.new_mark();
  for (FaceHandle f : domain.faces) {
    if (m.status(f).deleted()) continue;
    for (VertexHandle v : face_vertices(m, f)) {
      if (mesh.vertex_marked(v, seen)) continue;
      mesh.set_vertex_mark(v, seen);
      if (!m.is_boundary(v) && valence(m, v) > max_valence) poles.push_back(v);
    }
  }
  // note: domain order, so replay is deterministic
  for (const VertexHandle p : poles) {
    if (m.status(p).deleted() || m.is_boundary(p)) continue;
    int val = valence(m, p);
    if (val <= max_valence) continue;
    HalfedgeHandle longest;
    float longest_len = -1.0f;
    for (const HalfedgeHandle h : outgoing(m, p)) {
      const float len = (m.point(m.to_vertex_handle(h)) - m.point(p)).sqrnorm();
      if (len > longest_len && !m.is_boundary(m.edge_handle(h))) {
        longest_len = len;
        longest = h;
      }
    }
    if (!longest.is_valid()) continue;
    const Vec3 mid = (m.point(p) + m.point(m.to_vertex_handle(longest))) * 0.5f;
    const VertexHandle q = mesh.split_edge(m.edge_handle(longest), mid).vertex;
    ++stats.poles_split;
    // q starts with 4 edges; each flip of an edge of p next to q hands one of p's to q
    // (quad p, q, y, z: diagonal p-y becomes q-z), alternately on either side of p-q
    int q_val = 4;
    for (int side = 0; val - q_val > 1; side ^= 1) {
      const HalfedgeHandle pq = halfedge_between(m, p, q);
      if (!pq.is_valid()) break;
      // side 0: the face left of p -> q is (p, q, y), flip y -> p; side 1: the face left of
      // q -> p is (q, p, w), flip p -> w
      const HalfedgeHandle h = side == 0 ? m.prev_halfedge_handle(pq)
                                         : m.next_halfedge_handle(m.opposite_halfedge_handle(pq));
      if (!flip_if_surface_kept(mesh, m.edge_handle(h), scratch)) {
        // the other side may still take one
        const HalfedgeHandle g = side == 1 ? m.prev_halfedge_handle(pq)
                                           : m.next_halfedge_handle(m.opposite_halfedge_handle(pq));
        if (!flip_if_surface_kept(mesh, m.edge_handle(g), scratch)) break;
      }
      ++stats.edges_flipped;
      --val;
      ++q_val;
    }
  }
  return stats;
}

FlipStats flip_edges(AdaptiveMesh& mesh, const FaceSet& domain, float detail,
                     const FlipOptions& options) {
  FlipScratch scratch;
  return flip_edges(mesh, domain, detail, options, scratch);
}

}  // namespace sculpt::engine
