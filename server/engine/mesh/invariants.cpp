#include "engine/mesh/invariants.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "engine/mesh/geometry.h"
#include "engine/mesh/surface_quality.h"

namespace sculpt::engine {
namespace {

std::string num(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", x);
  return buf;
}

std::string str(std::size_t x) { return std::to_string(x); }
std::string str(int x) { return std::to_string(x); }

// The check, one method per phase. Phases walk the arrays by index instead of using
// OpenMesh's iterators and circulators (which assume valid links) and range-check every
// handle they follow.
class Checker {
 public:
  Checker(const TriMesh& mesh, const InvariantOptions& opts)
      : mesh_(mesh),
        opts_(opts),
        nv_(static_cast<int>(mesh.n_vertices())),
        ne_(static_cast<int>(mesh.n_edges())),
        nf_(static_cast<int>(mesh.n_faces())),
        // note: raw arrays, read once; mesh.status(h) and mesh.point(v) look the property
        // up (with a dynamic_cast) on every call, which made up most of the check's time
        vertex_status_(mesh.property(mesh.vertex_status_pph()).data()),
        halfedge_status_(mesh.property(mesh.halfedge_status_pph()).data()),
        edge_status_(mesh.property(mesh.edge_status_pph()).data()),
        face_status_(mesh.property(mesh.face_status_pph()).data()),
        points_(mesh.points()) {}

  InvariantReport run() {
    count_live();
    check_vertex_positions();
    check_faces();
    check_halfedges();
    check_vertex_fans();
    check_duplicate_edges();
    check_duplicate_faces();
    check_topology();
    check_self_intersections();
    report_.bends_over_30 = bends_.over_30;
    report_.bends_over_60 = bends_.over_60;
    report_.bends_over_90 = bends_.over_90;
    report_.max_bend_deg = bends_.edges > 0 ? bends_.max_bend_deg() : 0.0;
    report_.ok = report_.n_problems == 0;
    return std::move(report_);
  }

 private:
  bool vertex_deleted(int i) const { return vertex_status_[i].deleted(); }
  bool edge_deleted(int i) const { return edge_status_[i].deleted(); }
  bool face_deleted(int i) const { return face_status_[i].deleted(); }

  // --- handle predicates (range-checked) -------------------------------------------------
  bool live_vertex(VertexHandle v) const {
    return v.idx() >= 0 && v.idx() < nv_ && !vertex_deleted(v.idx());
  }
  bool live_face(FaceHandle f) const {
    return f.idx() >= 0 && f.idx() < nf_ && !face_deleted(f.idx());
  }
  // a halfedge is live when its edge is (OpenMesh stores halfedge 2e and 2e+1 with edge e)
  bool live_halfedge(HalfedgeHandle h) const {
    return h.idx() >= 0 && h.idx() < 2 * ne_ && !edge_deleted(h.idx() >> 1);
  }

  // from-vertex of a live halfedge, without following anything but the opposite
  VertexHandle from(HalfedgeHandle h) const {
    return mesh_.to_vertex_handle(mesh_.opposite_halfedge_handle(h));
  }

  void problem(std::size_t& counter, const std::string& message) {
    ++counter;
    ++report_.n_problems;
    if (report_.problems.size() < InvariantReport::kMaxProblems)
      report_.problems.push_back(message);
  }

  // --- phases ----------------------------------------------------------------------------
  void count_live() {
    for (int i = 0; i < nv_; ++i)
      if (!vertex_deleted(i)) ++report_.n_vertices;
    for (int i = 0; i < ne_; ++i)
      if (!edge_deleted(i)) ++report_.n_edges;
    for (int i = 0; i < nf_; ++i)
      if (!face_deleted(i)) ++report_.n_faces;
    report_.euler_characteristic = static_cast<long>(report_.n_vertices) -
                                   static_cast<long>(report_.n_edges) +
                                   static_cast<long>(report_.n_faces);
  }

  void check_vertex_positions() {
    for (int i = 0; i < nv_; ++i) {
      if (vertex_deleted(i)) continue;
      const Vec3& p = points_[i];
      if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2]))
        problem(report_.non_finite_vertices, "vertex " + str(i) + ": non-finite position");
    }
  }

  // links of every live halfedge and folds across every interior edge (after check_faces,
  // which computes the face normals); also counts outgoing and outgoing boundary halfedges
  // per vertex for the fan check
  void check_halfedges() {
    out_count_.assign(nv_, 0);
    boundary_out_count_.assign(nv_, 0);
    for (int e = 0; e < ne_; ++e) {
      const EdgeHandle eh(e);
      if (edge_deleted(e)) continue;
      const HalfedgeHandle h0 = mesh_.halfedge_handle(eh, 0), h1 = mesh_.halfedge_handle(eh, 1);
      if (halfedge_status_[h0.idx()].deleted() || halfedge_status_[h1.idx()].deleted())
        problem(report_.broken_links, "edge " + str(e) + ": live edge with a deleted halfedge");
      const VertexHandle a = mesh_.to_vertex_handle(h1), b = mesh_.to_vertex_handle(h0);
      if (!live_vertex(a) || !live_vertex(b)) {
        problem(report_.deleted_elements_referenced,
                "edge " + str(e) + ": references a deleted or invalid vertex");
        continue;
      }
      if (a == b) {
        problem(report_.broken_links, "edge " + str(e) + ": loop at vertex " + str(a.idx()));
        continue;
      }
      const bool boundary0 = !mesh_.face_handle(h0).is_valid();
      const bool boundary1 = !mesh_.face_handle(h1).is_valid();
      if (boundary0 && boundary1)
        problem(report_.broken_links, "edge " + str(e) + ": no incident face");
      else if (boundary0 || boundary1)
        ++report_.boundary_edges;
      else
        check_fold(e, mesh_.face_handle(h0), mesh_.face_handle(h1));
      for (const HalfedgeHandle h : {h0, h1}) check_halfedge_links(h);
      ++out_count_[a.idx()];
      ++out_count_[b.idx()];
      if (boundary0) ++boundary_out_count_[a.idx()];
      if (boundary1) ++boundary_out_count_[b.idx()];
    }
  }

  void check_halfedge_links(HalfedgeHandle h) {
    // note: names are built only when a problem is reported (this runs per halfedge)
    auto name = [&] { return "halfedge " + str(h.idx()); };
    const FaceHandle f = mesh_.face_handle(h);
    if (f.is_valid() && !live_face(f)) {
      problem(report_.deleted_faces_referenced,
              name() + ": references deleted or invalid face " + str(f.idx()));
    }
    const HalfedgeHandle next = mesh_.next_halfedge_handle(h);
    if (!live_halfedge(next)) {
      problem(report_.deleted_elements_referenced,
              name() + ": next is a deleted or invalid halfedge");
      return;
    }
    // note: prev(next(h)) == h for every live h makes next a bijection and prev its
    // inverse, so prev needs no check of its own
    if (mesh_.prev_halfedge_handle(next) != h)
      problem(report_.broken_links, name() + ": prev(next) is not itself");
    else if (from(next) != mesh_.to_vertex_handle(h))
      problem(report_.broken_links, name() + ": next does not start at its to-vertex");
    else if (mesh_.face_handle(next) != f)
      problem(report_.broken_links, name() + ": next lies in another face");
  }

  // every live face: a 3-loop of halfedges naming it, 3 distinct live vertices, area, angle
  void check_faces() {
    unit_normals_.assign(nf_, Vec3(0.0f));
    triples_.reserve(report_.n_faces);
    for (int i = 0; i < nf_; ++i) {
      const FaceHandle f(i);
      if (face_deleted(i)) continue;
      auto name = [&] { return "face " + str(i); };
      std::array<HalfedgeHandle, 3> hs;
      hs[0] = mesh_.halfedge_handle(f);
      bool links_ok = live_halfedge(hs[0]);
      for (int k = 1; k < 3 && links_ok; ++k) {
        hs[k] = mesh_.next_halfedge_handle(hs[k - 1]);
        links_ok = live_halfedge(hs[k]);
      }
      if (!links_ok) {
        problem(report_.deleted_elements_referenced,
                name() + ": halfedge loop reaches a deleted or invalid halfedge");
        continue;
      }
      if (mesh_.next_halfedge_handle(hs[2]) != hs[0]) {
        problem(report_.non_triangles,
                name() + ": not a triangle (valence " + loop_length(hs[0]) + ")");
        continue;
      }
      if (mesh_.face_handle(hs[0]) != f || mesh_.face_handle(hs[1]) != f ||
          mesh_.face_handle(hs[2]) != f) {
        problem(report_.broken_links, name() + ": its halfedges name another face");
        continue;
      }
      const VertexHandle a = mesh_.to_vertex_handle(hs[0]), b = mesh_.to_vertex_handle(hs[1]),
                         c = mesh_.to_vertex_handle(hs[2]);
      if (!live_vertex(a) || !live_vertex(b) || !live_vertex(c)) {
        problem(report_.deleted_elements_referenced,
                name() + ": references a deleted or invalid vertex");
        continue;
      }
      if (a == b || b == c || c == a) {
        problem(report_.broken_links, name() + ": repeated vertex");
        continue;
      }
      check_face_geometry(f, points_[a.idx()], points_[b.idx()], points_[c.idx()]);
      std::array<int, 3> t = {a.idx(), b.idx(), c.idx()};
      std::sort(t.begin(), t.end());
      triples_.push_back({t[0], t[1], t[2], i});
    }
  }

  // length of the next-loop from h, or "more than 64"
  std::string loop_length(HalfedgeHandle h) const {
    HalfedgeHandle cur = h;
    for (int n = 1; n <= 64; ++n) {
      cur = mesh_.next_halfedge_handle(cur);
      if (!live_halfedge(cur)) return "broken";
      if (cur == h) return str(n);
    }
    return "more than 64";
  }

  void check_face_geometry(FaceHandle f, const Vec3& pa, const Vec3& pb, const Vec3& pc) {
    // note: double, so the 1e-12 area threshold is not lost in float rounding
    const double ux = double{pb[0]} - pa[0], uy = double{pb[1]} - pa[1], uz = double{pb[2]} - pa[2];
    const double vx = double{pc[0]} - pa[0], vy = double{pc[1]} - pa[1], vz = double{pc[2]} - pa[2];
    const double nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
    const double len = std::sqrt(nx * nx + ny * ny + nz * nz);
    const double area = 0.5 * len;
    if (!std::isfinite(area)) return;  // reported with the vertex
    if (area < opts_.min_area) {
      problem(report_.degenerate_faces, "face " + str(f.idx()) + ": degenerate, area " + num(area));
      return;
    }
    unit_normals_[f.idx()] = Vec3(static_cast<float>(nx / len), static_cast<float>(ny / len),
                                  static_cast<float>(nz / len));
    if (opts_.min_angle_rad > 0.0) {
      const double angle = min_angle(pa, pb, pc);
      if (angle < opts_.min_angle_rad)
        problem(report_.degenerate_faces,
                "face " + str(f.idx()) + ": degenerate, min angle " + num(angle) + " rad");
    }
  }

  // an interior edge whose two faces point (nearly) opposite ways
  void check_fold(int e, FaceHandle f0, FaceHandle f1) {
    if (!live_face(f0) || !live_face(f1)) return;  // reported with the halfedge
    const Vec3& n0 = unit_normals_[f0.idx()];
    const Vec3& n1 = unit_normals_[f1.idx()];
    if (n0.sqrnorm() == 0.0f || n1.sqrnorm() == 0.0f) return;  // degenerate, reported
    const double d = OpenMesh::dot(n0, n1);
    bends_.add(d);
    if (d < opts_.fold_dot)
      problem(report_.folded_edges, "edge " + str(e) + ": folded, faces " + str(f0.idx()) +
                                        " and " + str(f1.idx()) + ", normal dot " + num(d));
  }

  // the faces around each vertex form one fan: rotating around the vertex from its outgoing
  // halfedge reaches every outgoing halfedge, with at most one boundary gap
  void check_vertex_fans() {
    const bool links_verified =
        report_.broken_links == 0 && report_.deleted_elements_referenced == 0;
    for (int i = 0; i < nv_; ++i) {
      const VertexHandle v(i);
      if (vertex_deleted(i)) continue;
      auto name = [&] { return "vertex " + str(i); };
      const int n_out = out_count_[i];
      const HalfedgeHandle start = mesh_.halfedge_handle(v);
      if (n_out == 0) {
        if (start.is_valid())
          problem(report_.broken_links, name() + ": has no edge but an outgoing halfedge");
        else
          problem(report_.isolated_vertices, name() + ": isolated");
        continue;
      }
      if (!live_halfedge(start) || from(start) != v) {
        problem(report_.broken_links, name() + ": outgoing halfedge is deleted or not its own");
        continue;
      }
      if (boundary_out_count_[i] > 1) {
        problem(report_.non_manifold_vertices,
                name() + ": non-manifold, " + str(boundary_out_count_[i]) + " boundary gaps");
        continue;
      }
      // note: OpenMesh's is_boundary(v) relies on a boundary vertex pointing at its boundary
      // outgoing halfedge
      if (boundary_out_count_[i] == 1 && mesh_.face_handle(start).is_valid()) {
        problem(report_.broken_links, name() + ": outgoing halfedge is not the boundary one");
        continue;
      }
      int steps = 0;
      HalfedgeHandle cur = start;
      do {
        const HalfedgeHandle next = mesh_.next_halfedge_handle(mesh_.opposite_halfedge_handle(cur));
        // note: with every link verified, next is live and starts at v; skipping the
        // re-check halves the random reads of this loop
        if (!links_verified && (!live_halfedge(next) || from(next) != v)) {
          steps = -1;
          break;
        }
        cur = next;
        ++steps;
      } while (cur != start && steps <= n_out);
      if (steps == -1)
        problem(report_.broken_links, name() + ": rotation leaves the vertex");
      else if (cur != start || steps != n_out)
        problem(report_.non_manifold_vertices, name() + ": non-manifold, rotation reaches " +
                                                   str(std::min(steps, n_out)) + " of " +
                                                   str(n_out) + " outgoing halfedges");
    }
  }

  // two live edges joining the same vertex pair (how a non-manifold edge looks in a
  // halfedge mesh): bucket neighbours per vertex, sort each small bucket
  void check_duplicate_edges() {
    std::vector<int> offset(nv_ + 1, 0);
    for (int i = 0; i < nv_; ++i) offset[i + 1] = offset[i] + out_count_[i];
    std::vector<int> fill(offset.begin(), offset.end() - 1);
    std::vector<int> neighbours(offset[nv_]);
    for (int e = 0; e < ne_; ++e) {
      const EdgeHandle eh(e);
      if (edge_deleted(e)) continue;
      const VertexHandle a = mesh_.to_vertex_handle(mesh_.halfedge_handle(eh, 1));
      const VertexHandle b = mesh_.to_vertex_handle(mesh_.halfedge_handle(eh, 0));
      if (!live_vertex(a) || !live_vertex(b) || a == b) continue;  // reported
      neighbours[fill[a.idx()]++] = b.idx();
      neighbours[fill[b.idx()]++] = a.idx();
    }
    for (int i = 0; i < nv_; ++i) {
      const auto first = neighbours.begin() + offset[i], last = neighbours.begin() + offset[i + 1];
      std::sort(first, last);
      for (auto it = first; it + 1 < last; ++it) {
        // note: report each pair once, from its lower vertex
        if (*it == *(it + 1) && i < *it && (it + 2 == last || *(it + 2) != *it))
          problem(report_.non_manifold_edges, "vertices " + str(i) + " and " + str(*it) +
                                                  ": joined by more than one edge (non-manifold)");
      }
    }
  }

  // faces with the same sorted vertex triple: counting sort by the smallest vertex, then
  // sort each (small) bucket
  void check_duplicate_faces() {
    std::vector<int> offset(nv_ + 1, 0);
    for (const Triple& t : triples_) ++offset[t.a + 1];
    for (int i = 0; i < nv_; ++i) offset[i + 1] += offset[i];
    std::vector<int> fill(offset.begin(), offset.end() - 1);
    std::vector<Triple> sorted(triples_.size());
    for (const Triple& t : triples_) sorted[fill[t.a]++] = t;
    auto key = [](const Triple& t) { return std::tuple(t.b, t.c, t.face); };
    for (int i = 0; i < nv_; ++i) {
      const auto first = sorted.begin() + offset[i], last = sorted.begin() + offset[i + 1];
      std::sort(first, last, [&](const Triple& x, const Triple& y) { return key(x) < key(y); });
      for (auto it = first; it + 1 < last; ++it) {
        if (it->b == (it + 1)->b && it->c == (it + 1)->c)
          problem(report_.duplicate_faces,
                  "faces " + str(it->face) + " and " + str((it + 1)->face) + ": same vertices (" +
                      str(it->a) + ", " + str(it->b) + ", " + str(it->c) + ")");
      }
    }
  }

  void check_topology() {
    if (opts_.expected_euler && report_.euler_characteristic != *opts_.expected_euler) {
      std::size_t counter = 0;
      problem(counter, "euler characteristic " + std::to_string(report_.euler_characteristic) +
                           ", expected " + std::to_string(*opts_.expected_euler));
    }
    if (opts_.expect_closed && report_.boundary_edges > 0) {
      std::size_t counter = 0;
      problem(counter, str(report_.boundary_edges) + " boundary edges, expected a closed mesh");
    }
  }

  // faces passing through each other; only on sound links, which the count walks
  void check_self_intersections() {
    if (!opts_.check_self_intersections) return;
    if (report_.broken_links > 0 || report_.deleted_elements_referenced > 0 ||
        report_.deleted_faces_referenced > 0 || report_.non_triangles > 0)
      return;
    std::vector<std::pair<FaceHandle, FaceHandle>> listed;
    const std::size_t n = count_intersecting_pairs(mesh_, nullptr, opts_.min_area, &listed,
                                                   InvariantReport::kMaxProblems);
    for (const auto& [f, g] : listed)
      problem(report_.intersecting_pairs,
              "faces " + str(f.idx()) + " and " + str(g.idx()) + ": intersect");
    // note: the pairs not listed still count, as every other counter does
    report_.intersecting_pairs += n - listed.size();
    report_.n_problems += n - listed.size();
  }

  struct Triple {
    int a, b, c;  // sorted vertex indices
    int face;
  };

  const TriMesh& mesh_;
  const InvariantOptions& opts_;
  const int nv_, ne_, nf_;
  const OpenMesh::Attributes::StatusInfo* vertex_status_;
  const OpenMesh::Attributes::StatusInfo* halfedge_status_;
  const OpenMesh::Attributes::StatusInfo* edge_status_;
  const OpenMesh::Attributes::StatusInfo* face_status_;
  const Vec3* points_;
  InvariantReport report_;
  std::vector<int> out_count_, boundary_out_count_;
  std::vector<Vec3> unit_normals_;
  std::vector<Triple> triples_;
  BendTally bends_;
};

}  // namespace

std::string InvariantReport::summary() const {
  const std::string counts = "V=" + str(n_vertices) + " E=" + str(n_edges) + " F=" + str(n_faces) +
                             " chi=" + std::to_string(euler_characteristic) +
                             " boundary=" + str(boundary_edges);
  if (ok) return "ok: " + counts;
  std::string s = str(n_problems) + " problem" + (n_problems == 1 ? "" : "s") + " (" + counts + ")";
  for (const std::string& p : problems) s += "; " + p;
  if (n_problems > problems.size()) s += "; ...";
  return s;
}

InvariantReport check_invariants(const TriMesh& mesh, const InvariantOptions& opts) {
  return Checker(mesh, opts).run();
}

}  // namespace sculpt::engine
