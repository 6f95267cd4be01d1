#include "engine/ops/decimate.h"

#include <algorithm>
#include <vector>

#include "engine/mesh/geometry.h"

namespace sculpt::engine {
namespace {

class Decimator {
 public:
  Decimator(AdaptiveMesh& mesh, FaceSet& domain, float detail, const DecimateOptions& options)
      : mesh_(mesh),
        m_(mesh.mesh()),
        domain_(domain),
        detail_(detail),
        threshold_(incircle_threshold(detail)),
        options_(options) {}

  DecimateStats run() {
    collect_short_edges();
    for (const Candidate& c : candidates_) {
      const EdgeHandle e(c.edge);
      if (m_.status(e).deleted()) continue;
      const HalfedgeHandle h = m_.halfedge_handle(e, 0);
      const Vec3 a = m_.point(m_.from_vertex_handle(h)), b = m_.point(m_.to_vertex_handle(h));
      // note: recheck, earlier collapses moved these vertices
      if ((b - a).sqrnorm() >= limit2_) continue;
      const Vec3 mid = (a + b) * 0.5f;
      if (!collapse_keeps_quality(h, mid)) continue;
      if (mesh_.collapse_edge(h, mid)) ++stats_.edges_collapsed;
    }
    return stats_;
  }

 private:
  struct Candidate {
    float length2;
    int edge;
    bool operator<(const Candidate& o) const {
      return length2 < o.length2 || (length2 == o.length2 && edge < o.edge);
    }
  };

  // edges with both faces in the domain, shorter than collapse_ratio * detail, shortest first
  void collect_short_edges() {
    const float limit = options_.collapse_ratio * detail_;
    limit2_ = limit * limit;
    const std::uint32_t seen = mesh_.new_mark();
    candidates_.clear();
    for (FaceHandle f : domain_.faces) {
      if (m_.status(f).deleted()) continue;
      for (auto h : face_halfedges(m_, f)) {
        const EdgeHandle e = m_.edge_handle(h);
        if (mesh_.edge_marked(e, seen)) continue;
        mesh_.set_edge_mark(e, seen);
        const FaceHandle g = m_.opposite_face_handle(h);
        if (!g.is_valid() || !domain_.contains(mesh_, g)) continue;
        const float l2 = m_.calc_edge_sqr_length(e);
        if (l2 < limit2_) candidates_.push_back({l2, e.idx()});
      }
    }
    std::sort(candidates_.begin(), candidates_.end());
  }

  bool all_faces_in_domain(VertexHandle v) const {
    for (auto f : faces_around(m_, v))
      if (!domain_.contains(mesh_, f)) return false;
    return true;
  }

  // The collapse of h (from-vertex into to-vertex, survivor at p) must keep every face of
  // the domain, flip no face, make no pole and no edge longer than the detail size.
  bool collapse_keeps_quality(HalfedgeHandle h, const Vec3& p) const {
    const VertexHandle v0 = m_.from_vertex_handle(h), v1 = m_.to_vertex_handle(h);
    if (!all_faces_in_domain(v0) || !all_faces_in_domain(v1)) return false;
    if (static_cast<int>(valence(m_, v0) + valence(m_, v1)) - 4 > options_.max_valence)
      return false;
    const float max_edge2 = detail_ * detail_;
    const FaceHandle fl = m_.face_handle(h), fr = m_.opposite_face_handle(h);
    for (VertexHandle v : {v0, v1}) {
      for (auto fh : outgoing(m_, v)) {
        const FaceHandle f = m_.face_handle(fh);
        if (!f.is_valid() || f == fl || f == fr) continue;
        // the face (v, x, y) becomes (p, x, y)
        const VertexHandle x = m_.to_vertex_handle(fh);
        const VertexHandle y = m_.to_vertex_handle(m_.next_halfedge_handle(fh));
        const Vec3 px = m_.point(x), py = m_.point(y);
        const Vec3 before = area_vector(m_.point(v), px, py);
        const Vec3 after = area_vector(p, px, py);
        const float nb = before.norm(), na = after.norm();
        if (na <= 1e-4f * std::max((px - p).sqrnorm(), (py - px).sqrnorm()) || nb <= 0.0f)
          return false;
        if (OpenMesh::dot(before, after) < options_.min_normal_dot * nb * na) return false;
        if ((px - p).sqrnorm() > max_edge2) return false;
        if (incircle_radius(p, px, py) > threshold_) return false;
        // nor may it fold against the face across its far edge (x, y)
        const HalfedgeHandle link = m_.next_halfedge_handle(fh);
        const FaceHandle g = m_.opposite_face_handle(link);
        if (g.is_valid() && g != fl && g != fr) {
          const HalfedgeHandle gh = m_.opposite_halfedge_handle(link);
          const Vec3 pz = m_.point(m_.to_vertex_handle(m_.next_halfedge_handle(gh)));
          const Vec3 ng = area_vector(py, px, pz);
          if (OpenMesh::dot(after, ng) < -0.5f * na * ng.norm()) return false;
        }
      }
    }
    // faces around the survivor must not fold against each other either
    star_.clear();
    for (VertexHandle v : {v0, v1}) {
      for (auto fh : outgoing(m_, v)) {
        const FaceHandle f = m_.face_handle(fh);
        if (!f.is_valid() || f == fl || f == fr) continue;
        const VertexHandle x = m_.to_vertex_handle(fh);
        const VertexHandle y = m_.to_vertex_handle(m_.next_halfedge_handle(fh));
        star_.push_back({x, y, area_vector(p, m_.point(x), m_.point(y))});
      }
    }
    for (const StarFace& a : star_) {
      for (const StarFace& b : star_) {
        if (a.y != b.x) continue;  // a and b share the edge (p, a.y)
        if (OpenMesh::dot(a.n, b.n) < -0.5f * a.n.norm() * b.n.norm()) return false;
      }
    }
    return true;
  }

  struct StarFace {
    VertexHandle x, y;
    Vec3 n;
  };
  mutable std::vector<StarFace> star_;

  AdaptiveMesh& mesh_;
  const TriMesh& m_;
  FaceSet& domain_;
  float detail_;
  float threshold_;
  const DecimateOptions& options_;
  float limit2_ = 0.0f;
  std::vector<Candidate> candidates_;
  DecimateStats stats_;
};

}  // namespace

DecimateStats decimate(AdaptiveMesh& mesh, FaceSet& domain, float detail,
                       const DecimateOptions& options) {
  return Decimator(mesh, domain, detail, options).run();
}

}  // namespace sculpt::engine
