#include "engine/ops/subdivide.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

#include "engine/mesh/geometry.h"

namespace sculpt::engine {
namespace {

// One call of subdivide(): repeated 1:4 passes over the faces that still exceed the
// threshold, each pass a red-green refinement.
// A closure neighbour more than this many times the size (incircle radius) of the face
// that splits its edge is split 1:4 as well.
constexpr float kGradingRatio = 2.0f;

// A neighbour is halved only if both halves keep a smallest angle above 12 degrees;
// otherwise it is split 1:4 (which keeps its angles).
const float kGreenMinAngleCosine = std::cos(15.0f * 3.14159265f / 180.0f);

class Subdivider {
 public:
  Subdivider(AdaptiveMesh& mesh, FaceSet& domain, const Vec3& center, float radius, float detail,
             const SubdivideOptions& options, SubdivideScratch& scratch,
             std::vector<FaceHandle>* changed)
      : changed_(changed),
        mesh_(mesh),
        m_(mesh.mesh()),
        domain_(domain),
        center_(center),
        radius_(radius),
        threshold_(incircle_threshold(detail)),
        options_(options),
        check_(scratch.check),
        next_check_(scratch.next_check),
        red_(scratch.red),
        promoted_(scratch.promoted),
        children_(scratch.children),
        queue_(scratch.queue),
        edges_(scratch.edges),
        connections_(scratch.connections),
        points_(scratch.points),
        new_vertices_(scratch.new_vertices),
        red_stamps_(scratch.is_red) {
    // note: a call starts from empty lists whatever the last call left
    check_.clear();
    next_check_.clear();
    red_.clear();
    promoted_.clear();
    children_.clear();
    queue_.clear();
    edges_.clear();
    connections_.clear();
    points_.clear();
    new_vertices_.clear();
  }

  SubdivideStats run() {
    check_.clear();
    for (FaceHandle f : domain_.faces)
      if (!options_.ball_only || (!m_.status(f).deleted() && meets_ball(f))) check_.push_back(f);
    while (stats_.passes < options_.max_passes) {
      select_faces_to_split();
      if (red_.empty()) break;
      const bool over_budget = stats_.faces_split + red_.size() > options_.max_split_faces;
      if (over_budget) {
        // split what the budget allows; the rest converges over the next dabs
        const std::size_t allowed = options_.max_split_faces > stats_.faces_split
                                        ? options_.max_split_faces - stats_.faces_split
                                        : 0;
        for (std::size_t i = allowed; i < red_.size(); ++i)
          red_stamps_.unset(static_cast<std::size_t>(red_[i].idx()));
        red_.resize(allowed);
        stats_.converged = false;
        if (red_.empty()) break;
      }
      ++stats_.passes;
      close_red_green();
      split_marked_edges();
      flip_red_connections();
      move_to_edge_points();
      collect_children();
      if (over_budget) return stats_;
    }
    if (stats_.passes == options_.max_passes) {
      select_faces_to_split();
      stats_.converged = red_.empty();
    }
    return stats_;
  }

 private:
  bool exceeds(FaceHandle f) const {
    const auto [a, b, c] = face_points(m_, f).p;
    // incircle radius 2A / P > t, without the division
    const float perimeter = (b - a).norm() + (c - b).norm() + (a - c).norm();
    return area_vector(a, b, c).norm() > threshold_ * perimeter;
  }

  // Halving `f` at the midpoint of its marked edge leaves both halves with a smallest angle
  // of at least kGreenMinAngle.
  bool halving_keeps_shape(FaceHandle f) const {
    for (HalfedgeHandle h : face_halfedges(m_, f)) {
      if (!mesh_.edge_marked(m_.edge_handle(h), edge_mark_)) continue;
      const Vec3 a = m_.point(m_.from_vertex_handle(h)), b = m_.point(m_.to_vertex_handle(h));
      const Vec3 c = m_.point(m_.to_vertex_handle(m_.next_halfedge_handle(h)));
      const Vec3 mid = (a + b) * 0.5f;
      return std::max(min_angle_cosine(a, mid, c), min_angle_cosine(mid, b, c)) <=
             kGreenMinAngleCosine;
    }
    return true;
  }

  float incircle(FaceHandle f) const {
    const auto [a, b, c] = face_points(m_, f).p;
    return incircle_radius(a, b, c);
  }

  bool meets_ball(FaceHandle f) const {
    const auto [a, b, c] = face_points(m_, f).p;
    return triangle_intersects_sphere(a, b, c, center_, radius_);
  }

  void set_red(FaceHandle f) { red_stamps_.set(static_cast<std::size_t>(f.idx())); }
  bool is_red(FaceHandle f) const { return red_stamps_.is_set(static_cast<std::size_t>(f.idx())); }

  // faces of the check list that are in the domain, alive and above the threshold
  void select_faces_to_split() {
    red_.clear();
    red_stamps_.begin_pass(m_.n_faces());
    for (FaceHandle f : check_) {
      if (m_.status(f).deleted() || !domain_.contains(mesh_, f) || is_red(f)) continue;
      if (!exceeds(f)) continue;
      set_red(f);
      red_.push_back(f);
    }
  }

  void mark_edge(EdgeHandle e) {
    if (mesh_.edge_marked(e, edge_mark_)) return;
    mesh_.set_edge_mark(e, edge_mark_);
    edges_.push_back(e);
  }

  int marked_edges(FaceHandle f) const {
    int n = 0;
    for (auto h : face_halfedges(m_, f))
      n += mesh_.edge_marked(m_.edge_handle(h), edge_mark_) ? 1 : 0;
    return n;
  }

  // Red faces get all three edges split. A neighbour with two split edges is promoted to
  // red (its third edge too); so is one more than kGradingRatio times the size of the red
  // face that split its edge, so sizes grade by about a factor of two across an edge
  // (halving a much coarser face again and again as its fine side refines would fan
  // slivers around its far corner). Promotion can cascade; a neighbour with a single split
  // edge otherwise stays green and is halved. No T-junctions either way.
  void close_red_green() {
    edge_mark_ = mesh_.new_mark();
    edges_.clear();
    for (FaceHandle f : red_)
      for (auto h : face_halfedges(m_, f)) mark_edge(m_.edge_handle(h));
    queue_.clear();
    auto enqueue_neighbours = [&](FaceHandle f) {
      const float size = incircle(f);
      for (auto h : face_halfedges(m_, f)) {
        const FaceHandle g = m_.opposite_face_handle(h);
        if (g.is_valid() && !is_red(g)) queue_.push_back({g, size});
      }
    };
    for (FaceHandle f : red_) enqueue_neighbours(f);
    // note: promotions for grading or shape stop at a cap (the face is halved instead), so
    // they cannot carry the refinement far from the brush; those for conformity never do
    const std::size_t promotion_cap = 2 * red_.size() + 64;
    while (!queue_.empty()) {
      const auto [g, splitter_size] = queue_.back();
      queue_.pop_back();
      if (is_red(g)) continue;
      if (marked_edges(g) < 2 &&
          (promoted_.size() >= promotion_cap ||
           (incircle(g) <= kGradingRatio * splitter_size && halving_keeps_shape(g))))
        continue;
      set_red(g);
      promoted_.push_back(g);
      for (auto h : face_halfedges(m_, g)) mark_edge(m_.edge_handle(h));
      enqueue_neighbours(g);
    }
  }

  // The new point of edge (a, b). The Loop edge mask 3/8 (a + b) + 1/8 (c + d) assumes a
  // regular mesh; on an adaptive one its tangential part shifts the point along the surface
  // toward a far opposite corner and can fold a neighbour. Only its component along the
  // edge normal is kept (the part that follows the curvature), at most an eighth of the
  // edge length.
  // Refinement must not reshape a hard surface: on a crease (kCreaseCosine: the faces bend more
  // than 45 degrees) the point is the midpoint, so a cube's edge stays sharp; on a flat pair the
  // Loop point is the midpoint anyway, so a flat face stays flat.
  // The vertex is inserted at the midpoint and moved to this point once the pass's
  // topology is final, by a guarded move (it falls back toward the midpoint rather than
  // fold a face).
  Vec3 edge_point(EdgeHandle e) const {
    const HalfedgeHandle h0 = m_.halfedge_handle(e, 0), h1 = m_.halfedge_handle(e, 1);
    const Vec3 a = m_.point(m_.to_vertex_handle(h0)), b = m_.point(m_.to_vertex_handle(h1));
    const Vec3 mid = (a + b) * 0.5f;
    if (!options_.loop_edge_points || m_.is_boundary(e)) return mid;
    const Vec3 c = m_.point(m_.to_vertex_handle(m_.next_halfedge_handle(h0)));
    const Vec3 d = m_.point(m_.to_vertex_handle(m_.next_halfedge_handle(h1)));
    const Vec3 n0 = area_vector(b, a, c), n1 = area_vector(a, b, d);
    const float l0 = n0.norm(), l1 = n1.norm();
    if (!(l0 > 0.0f) || !(l1 > 0.0f)) return mid;
    if (OpenMesh::dot(n0, n1) < kCreaseCosine * l0 * l1) return mid;
    const Vec3 loop = (a + b) * 0.375f + (c + d) * 0.125f;
    Vec3 n = n0 + n1;
    const float len = n.norm();
    if (len <= 0.0f) return mid;
    n /= len;
    const float limit = 0.125f * (b - a).norm();
    const float offset = std::clamp(OpenMesh::dot(loop - mid, n), -limit, limit);
    return mid + n * offset;
  }

  void split_marked_edges() {
    // note: ascending edge index, never set or hash order; replay must be bit-identical
    std::sort(edges_.begin(), edges_.end());
    points_.clear();
    for (EdgeHandle e : edges_) points_.push_back(edge_point(e));
    new_vertices_.clear();
    first_new_vertex_ = static_cast<int>(m_.n_vertices());
    connections_.clear();
    children_.clear();
    std::size_t green = 0;
    for (std::size_t i = 0; i < edges_.size(); ++i) {
      const HalfedgeHandle h = m_.halfedge_handle(edges_[i], 0);
      const Vec3 mid =
          (m_.point(m_.from_vertex_handle(h)) + m_.point(m_.to_vertex_handle(h))) * 0.5f;
      const SplitResult r = mesh_.split_edge(edges_[i], mid);
      if (points_[i] != mid) new_vertices_.push_back({r.vertex, points_[i]});
      for (int k = 0; k < 2; ++k) {
        if (!r.new_faces[k].is_valid()) continue;
        if (is_red(r.parent_faces[k])) set_red(r.new_faces[k]);
        children_.push_back(r.new_faces[k]);
        if (changed_) {
          changed_->push_back(r.parent_faces[k]);
          changed_->push_back(r.new_faces[k]);
        }
        connections_.push_back(r.connection_edges[k]);
      }
    }
    for (FaceHandle f : children_) green += is_red(f) ? 0 : 1;
    stats_.edges_split += edges_.size();
    stats_.faces_split += red_.size() + promoted_.size();
    stats_.closure_faces += green;
  }

  // Inside each red face exactly one connection edge joins a new vertex to an old corner;
  // flipping it turns the fan of the three splits into the 1:4 pattern.
  void flip_red_connections() {
    for (EdgeHandle e : connections_) {
      const HalfedgeHandle h = m_.halfedge_handle(e, 0);
      const bool new0 = m_.from_vertex_handle(h).idx() >= first_new_vertex_;
      const bool new1 = m_.to_vertex_handle(h).idx() >= first_new_vertex_;
      if (new0 == new1) continue;
      const FaceHandle f0 = m_.face_handle(h), f1 = m_.opposite_face_handle(h);
      if (!f0.is_valid() || !f1.is_valid() || !is_red(f0) || !is_red(f1)) continue;
      // note: on a strongly curved patch the 1:4 diagonal could fold; the fan stays then
      if (mesh_.flip_keeps_surface(e)) mesh_.flip_edge(e);
    }
  }

  void move_to_edge_points() {
    for (const auto& [v, p] : new_vertices_) mesh_.move_vertex_guarded(v, p);
  }

  // Next pass: the split domain faces and their children that still meet the ball.
  void collect_children() {
    next_check_.clear();
    for (FaceHandle f : children_) {
      if (domain_.contains(mesh_, f)) domain_.faces.push_back(f);
    }
    for (FaceHandle f : red_)
      if (meets_ball(f)) next_check_.push_back(f);
    for (FaceHandle f : children_)
      if (domain_.contains(mesh_, f) && meets_ball(f)) next_check_.push_back(f);
    std::sort(next_check_.begin(), next_check_.end());
    check_.swap(next_check_);
    promoted_.clear();
  }

  std::vector<FaceHandle>* changed_;
  AdaptiveMesh& mesh_;
  const TriMesh& m_;
  FaceSet& domain_;
  Vec3 center_;
  float radius_;
  float threshold_;
  const SubdivideOptions& options_;
  SubdivideStats stats_;

  // the scratch's buffers (subdivide.h)
  std::vector<FaceHandle>& check_;
  std::vector<FaceHandle>& next_check_;
  std::vector<FaceHandle>& red_;
  std::vector<FaceHandle>& promoted_;
  std::vector<FaceHandle>& children_;
  std::vector<std::pair<FaceHandle, float>>& queue_;
  std::vector<EdgeHandle>& edges_;
  std::vector<EdgeHandle>& connections_;
  std::vector<Vec3>& points_;
  std::vector<std::pair<VertexHandle, Vec3>>& new_vertices_;
  PassStamps& red_stamps_;  // the faces split 1:4 this pass
  std::uint32_t edge_mark_ = 0;
  int first_new_vertex_ = 0;
};

}  // namespace

SubdivideStats subdivide(AdaptiveMesh& mesh, FaceSet& domain, const Vec3& center, float radius,
                         float detail, const SubdivideOptions& options, SubdivideScratch& scratch,
                         std::vector<FaceHandle>* changed) {
  return Subdivider(mesh, domain, center, radius, detail, options, scratch, changed).run();
}

SubdivideStats subdivide(AdaptiveMesh& mesh, FaceSet& domain, const Vec3& center, float radius,
                         float detail, const SubdivideOptions& options,
                         std::vector<FaceHandle>* changed) {
  SubdivideScratch scratch;
  return subdivide(mesh, domain, center, radius, detail, options, scratch, changed);
}

}  // namespace sculpt::engine
