// The sculpt operator (paper section 3, figure 3): brush displacements with falloff inside
// the brush ball. Moves vertices only (through AdaptiveMesh::move_vertex_guarded); never
// changes topology. The formulas of each brush are documented in sculpt.h.

#include "engine/ops/sculpt.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "engine/mesh/geometry.h"
#include "engine/mesh/surface_quality.h"
#include "engine/ops/domain.h"

namespace sculpt::engine {
namespace {

using Affected = SculptScratch::Affected;
using Move = SculptScratch::Move;

// Unit vector along `v`, or zero when `v` has no usable length.
Vec3 normalized_or_zero(const Vec3& v) {
  const float len = v.norm();
  if (!(len > 0.0f) || !std::isfinite(len)) return Vec3(0.0f);
  return v / len;
}

// `v` without its component along the unit vector `n` (n may be zero: `v` unchanged).
Vec3 tangential(const Vec3& v, const Vec3& n) { return v - n * OpenMesh::dot(v, n); }

// One call of sculpt(): gathers the affected vertices, computes every target position from
// the old positions (Jacobi), then applies them in ascending handle order.
class SculptPass {
 public:
  SculptPass(AdaptiveMesh& mesh, const FaceSet& domain, const SculptInput& input,
             SculptScratch& scratch)
      : mesh_(mesh),
        domain_(domain),
        input_(input),
        radius_(input.radius_world),
        sign_(input.invert ? -1.0f : 1.0f),
        affected_(scratch.affected),
        moves_(scratch.moves),
        failing_(scratch.failing),
        moved_faces_(scratch.moved_faces),
        crossing_(scratch.crossing),
        pairs_(scratch.pairs),
        crossed_before_(scratch.crossed_before) {
    affected_.clear();
    moves_.clear();
    crossed_before_.clear();
  }

  SculptStats run(BrushTool tool, GrabRegion& grab) {
    // note: only moves that converge along the surface pile it up into pleats a fold check
    // between neighbours cannot see; Inflate swells a part of the surface into another (a
    // torus's tube into itself, a blob's sides back onto its plane) and inverted Flatten
    // multiplies the surface's height off the brush plane until a corner folds over. The
    // others skip the crossing check (it is most of their cost otherwise).
    pleats_ = tool == BrushTool::kPinch || tool == BrushTool::kCrease || tool == BrushTool::kGrab ||
              tool == BrushTool::kSnakeHook || tool == BrushTool::kInflate ||
              (tool == BrushTool::kFlatten && sign_ < 0.0f);
    switch (tool) {
      case BrushTool::kGrab:
        return grab_brush(grab);
      case BrushTool::kSnakeHook:
        return snake_hook();
      default:
        break;
    }
    collect(input_.center);
    if (affected_.empty()) return {};
    compute_area();
    switch (tool) {
      case BrushTool::kDraw:
        draw();
        break;
      case BrushTool::kInflate:
        inflate();
        break;
      case BrushTool::kClay:
        clay();
        break;
      case BrushTool::kFlatten:
        flatten();
        break;
      case BrushTool::kSmooth:
        smooth();
        break;
      case BrushTool::kPinch:
        pinch();
        break;
      case BrushTool::kCrease:
        crease();
        break;
      case BrushTool::kGrab:
      case BrushTool::kSnakeHook:
        break;  // handled above
    }
    return apply();
  }

 private:
  const TriMesh& m() const { return mesh_.mesh(); }
  float weight(const Affected& a) const { return a.falloff * input_.strength; }

  // the vertices of the domain's faces strictly inside the ball (center, radius),
  // deduplicated, ascending by handle index
  void collect(const Vec3& center) {
    const std::uint32_t seen = mesh_.new_mark();
    const float inv_radius = 1.0f / radius_;
    for (const FaceHandle f : domain_.faces) {
      if (m().status(f).deleted()) continue;
      for (const VertexHandle v : face_vertices(m(), f)) {
        if (mesh_.vertex_marked(v, seen)) continue;
        mesh_.set_vertex_mark(v, seen);
        const float dist = (m().point(v) - center).norm();
        if (!(dist < radius_)) continue;
        affected_.push_back({v, brush_falloff(dist * inv_radius)});
      }
    }
    // note: iterate by handle index, never by discovery or hash order; the same dab on the
    // same mesh must give bit-identical positions (replay)
    std::sort(affected_.begin(), affected_.end(),
              [](const Affected& a, const Affected& b) { return a.v.idx() < b.v.idx(); });
  }

  // the falloff-weighted area normal and area centre of the affected vertices
  void compute_area() {
    Vec3 normal_sum(0.0f), point_sum(0.0f);
    float weight_sum = 0.0f;
    for (const Affected& a : affected_) {
      normal_sum += m().normal(a.v) * a.falloff;
      point_sum += m().point(a.v) * a.falloff;
      weight_sum += a.falloff;
    }
    area_normal_ = normalized_or_zero(normal_sum);
    if (area_normal_ == Vec3(0.0f)) area_normal_ = normalized_or_zero(input_.normal);
    area_center_ = weight_sum > 0.0f ? point_sum / weight_sum : input_.center;
  }

  void push(VertexHandle v, const Vec3& target) {
    moves_.push_back({v, target, Vec3(0.0f), 1.0f, -1, true});
  }

  void draw() {
    const Vec3 step = area_normal_ * (sign_ * kDrawDepth * radius_);
    for (const Affected& a : affected_) push(a.v, m().point(a.v) + step * weight(a));
  }

  void inflate() {
    const float depth = sign_ * kDrawDepth * radius_;
    for (const Affected& a : affected_)
      push(a.v, m().point(a.v) + m().normal(a.v) * (depth * weight(a)));
  }

  void clay() {
    const Vec3 plane_point = area_center_ + area_normal_ * (sign_ * kDrawDepth * radius_);
    for (const Affected& a : affected_) {
      const Vec3 p = m().point(a.v);
      const float d = OpenMesh::dot(p - plane_point, area_normal_);
      // only the side the plane moves toward: below it (s = +1) or above it (s = -1)
      if (d * sign_ >= 0.0f) continue;
      push(a.v, p - area_normal_ * (d * weight(a)));
    }
  }

  void flatten() {
    for (const Affected& a : affected_) {
      const Vec3 p = m().point(a.v);
      const float d = OpenMesh::dot(p - area_center_, area_normal_);
      push(a.v, p - area_normal_ * (sign_ * d * weight(a)));
    }
  }

  // Inverted, it enhances detail: each vertex moves away from its 1-ring centroid along its
  // normal only (the tangential part would only crowd the triangles), by a quarter of the
  // smoothing step (half already raises a 78-degree bend at each of icosphere:3's vertices
  // on the standard stroke). Open borders are left as they are.
  void smooth() {
    for (const Affected& a : affected_) {
      const Vec3 p = m().point(a.v);
      // note: a boundary vertex averages only its boundary neighbours, so an open border
      // is smoothed along itself instead of shrinking into the surface
      const bool boundary = m().is_boundary(a.v);
      if (boundary && sign_ < 0.0f) continue;
      Vec3 sum(0.0f);
      int count = 0;
      for (const HalfedgeHandle h : outgoing(m(), a.v)) {
        if (boundary && !m().is_boundary(m().edge_handle(h))) continue;
        sum += m().point(m().to_vertex_handle(h));
        ++count;
      }
      if (count == 0) continue;
      const float w = std::clamp(weight(a), 0.0f, 1.0f);
      const Vec3 toward = sum / static_cast<float>(count) - p;
      if (sign_ > 0.0f) {
        push(a.v, p + toward * w);
      } else {
        const Vec3 n = m().normal(a.v);
        push(a.v, p - n * (0.25f * w * OpenMesh::dot(toward, n)));
      }
    }
  }

  void pinch() {
    for (const Affected& a : affected_) {
      const Vec3 p = m().point(a.v);
      const Vec3 d = tangential(input_.center - p, area_normal_) * (sign_ * 0.5f * weight(a));
      push(a.v, p + d);
    }
  }

  void crease() {
    const float depth = -sign_ * kDrawDepth * radius_;
    for (const Affected& a : affected_) {
      const Vec3 p = m().point(a.v);
      const float w = weight(a);
      const Vec3 carve = area_normal_ * (depth * w * w);
      const Vec3 pull = tangential(input_.center - p, area_normal_) * (0.5f * w);
      push(a.v, p + carve + pull);
    }
  }

  SculptStats grab_brush(GrabRegion& grab) {
    if (!input_.has_previous || grab.vertices.empty()) {
      // first dab of the stroke: capture the region, move nothing
      grab.vertices.clear();
      grab.weights.clear();
      collect(input_.center);
      const float hold = std::min(1.0f, 2.0f * input_.strength);
      for (const Affected& a : affected_) {
        grab.vertices.push_back(a.v);
        grab.weights.push_back(a.falloff * hold);
      }
      return {};
    }
    const Vec3 delta = input_.center - input_.previous_center;
    const std::size_t n = std::min(grab.vertices.size(), grab.weights.size());
    for (std::size_t i = 0; i < n; ++i) {
      const VertexHandle v = grab.vertices[i];
      if (!v.is_valid() || static_cast<std::size_t>(v.idx()) >= m().n_vertices()) continue;
      if (m().status(v).deleted()) continue;
      push(v, m().point(v) + delta * grab.weights[i]);
    }
    return apply();
  }

  SculptStats snake_hook() {
    if (!input_.has_previous) return {};
    // note: the pipeline selects the domain around the previous centre for Snake Hook
    collect(input_.previous_center);
    // note: along the area normal, at strength 0.5 and above, the inner half of the ball
    // follows the cursor whole and the outer half blends out, so a pull keeps its thickness
    // and its tip stays under the brush (with the plain falloff the tip lags, leaves the
    // ball and the pull stalls); along the surface the plain falloff drags, since a core
    // moved whole along the surface ploughs over the surface ahead of it
    compute_area();
    const Vec3 delta = input_.center - input_.previous_center;
    const Vec3 pull = area_normal_ * OpenMesh::dot(delta, area_normal_);
    const Vec3 drag = delta - pull;
    const float inv_radius = 1.0f / radius_;
    const float hold = std::min(1.0f, 2.0f * input_.strength);
    for (const Affected& a : affected_) {
      const float t = (m().point(a.v) - input_.previous_center).norm() * inv_radius;
      push(a.v, m().point(a.v) + pull * (hold * snake_hook_falloff(t)) + drag * weight(a));
    }
    return apply();
  }

  // Moves every vertex to its target at once, then pulls back toward where they were the
  // vertices whose faces fold or degenerate in that final configuration, with their moved
  // neighbours: a smooth displacement field passes whole, whatever its size against the
  // edges, and a fold is resolved by a smooth partial move, never by one vertex left behind
  // its ring (a move checked one vertex at a time against half-moved neighbours rejects
  // steps of an edge length or more and leaves jagged pits).
  SculptStats apply() {
    // note: moves_ ascend by vertex handle (collect() sorts; Grab keeps its capture order,
    // which collect() sorted), so a neighbour's move is found by binary search
    const std::uint32_t moved = mesh_.new_mark();
    std::size_t n_moved = 0;
    // note: a vertex whose faces fail the check before the dab (a sliver the brush met) is
    // not held back for it: that would leave it and its ring behind as a pit
    for (Move& mv : moves_) {
      mv.from = m().point(mv.v);
      mv.scale = mv.target == mv.from ? 0.0f : 1.0f;
      mv.checked = mv.scale > 0.0f && mesh_.move_keeps_surface(mv.v, mv.from);
    }
    for (Move& mv : moves_) {
      if (mv.scale == 0.0f) continue;
      mesh_.set_vertex_mark(mv.v, moved);
      mesh_.move_vertex(mv.v, mv.target);
      ++n_moved;
    }
    if (n_moved == 0) return {};
    auto find = [&](VertexHandle v) -> Move* {
      auto it = std::lower_bound(moves_.begin(), moves_.end(), v,
                                 [](const Move& a, VertexHandle b) { return a.v.idx() < b.idx(); });
      return it != moves_.end() && it->v == v ? &*it : nullptr;
    };
    // note: halve the steps of failing vertices and their moved 1-ring for kHalvings rounds,
    // then put them back where they were; rounds go on until every moved vertex passes
    // (each late round puts back at least one, and all back is the surface before the dab)
    constexpr int kHalvings = 6;
    for (int round = 0;; ++round) {
      failing_.clear();
      for (const Move& mv : moves_)
        if (mv.checked && mv.scale > 0.0f && !mesh_.move_keeps_surface(mv.v, m().point(mv.v)))
          failing_.push_back(mv.v);
      // note: the fold check compares a face with its neighbours only; a pleat two or three
      // rings wide (Pinch and Crease pile the surface up under the brush) passes it and
      // still crosses the surface, so once no face folds the moved faces are checked
      // against every face near them
      if (failing_.empty() && pleats_) collect_crossings(find);
      if (failing_.empty()) break;
      auto pull = [&](VertexHandle v) {
        if (!mesh_.vertex_marked(v, moved)) return;
        Move* mv = find(v);
        if (mv == nullptr || mv->scale == 0.0f || mv->pulled_in == round) return;
        mv->pulled_in = round;
        mv->scale = round >= kHalvings ? 0.0f : mv->scale * 0.5f;
        mesh_.move_vertex(v, mv->from + (mv->target - mv->from) * mv->scale);
      };
      for (VertexHandle v : failing_) {
        pull(v);
        for (const HalfedgeHandle h : outgoing(m(), v)) pull(m().to_vertex_handle(h));
      }
    }
    SculptStats stats;
    for (const Move& mv : moves_)
      if (m().point(mv.v) != mv.from) ++stats.vertices_moved;
    return stats;
  }

  // Appends to failing_ the corners of every pair of faces that intersect, one of them
  // around a vertex still (partly) moved, that did not intersect before the dab (a pair
  // that did is remembered and let be, as a face that folded before the dab is: holding
  // its vertices would leave a pit and not untangle it).
  template <class Find>
  void collect_crossings(Find& find) {
    moved_faces_.clear();
    for (const Move& mv : moves_) {
      if (mv.scale == 0.0f) continue;
      for (const FaceHandle f : faces_around(m(), mv.v)) moved_faces_.push_back(f);
    }
    if (moved_faces_.empty()) return;
    std::sort(moved_faces_.begin(), moved_faces_.end());
    moved_faces_.erase(std::unique(moved_faces_.begin(), moved_faces_.end()), moved_faces_.end());
    crossing_pairs(mesh_, moved_faces_, crossing_, pairs_);
    const auto before = [&](VertexHandle v) {
      const Move* mv = find(v);
      return mv != nullptr ? mv->from : m().point(v);
    };
    for (const auto& key : pairs_) {
      if (std::find(crossed_before_.begin(), crossed_before_.end(), key) != crossed_before_.end())
        continue;
      if (faces_intersect_at(m(), key.first, key.second, before)) {
        crossed_before_.push_back(key);
        continue;
      }
      for (const FaceHandle h : {key.first, key.second})
        for (const VertexHandle v : face_vertices(m(), h)) failing_.push_back(v);
    }
  }

  AdaptiveMesh& mesh_;
  const FaceSet& domain_;
  const SculptInput& input_;
  const float radius_;
  const float sign_;
  bool pleats_ = false;  // the tool's moves may pleat the surface (run())
  std::vector<Affected>& affected_;
  std::vector<Move>& moves_;
  std::vector<VertexHandle>& failing_;
  std::vector<FaceHandle>& moved_faces_;
  CrossingScratch& crossing_;
  std::vector<std::pair<FaceHandle, FaceHandle>>& pairs_;
  std::vector<std::pair<FaceHandle, FaceHandle>>& crossed_before_;
  Vec3 area_normal_{0.0f};
  Vec3 area_center_{0.0f};
};

}  // namespace

void extend_grab_region(const AdaptiveMesh& mesh, GrabRegion& grab, int first_new_vertex) {
  const TriMesh& m = mesh.mesh();
  if (grab.vertices.empty()) return;
  const auto weight_of = [&](VertexHandle v) -> float {
    const auto it =
        std::lower_bound(grab.vertices.begin(), grab.vertices.end(), v,
                         [](VertexHandle a, VertexHandle b) { return a.idx() < b.idx(); });
    if (it == grab.vertices.end() || *it != v) return -1.0f;
    return grab.weights[static_cast<std::size_t>(it - grab.vertices.begin())];
  };
  // note: new handles are larger than every old one, so appending keeps the order
  for (int i = first_new_vertex; i < static_cast<int>(m.n_vertices()); ++i) {
    const VertexHandle v(i);
    if (m.status(v).deleted()) continue;
    float sum = 0.0f;
    int counted = 0;
    bool touches_region = false;
    for (const HalfedgeHandle h : outgoing(m, v)) {
      const VertexHandle u = m.to_vertex_handle(h);
      const float w = weight_of(u);
      if (w >= 0.0f) {
        sum += w;
        touches_region = true;
        ++counted;
      } else if (u.idx() < first_new_vertex) {
        ++counted;  // an old vertex outside the region holds still: weight 0
      }
    }
    if (!touches_region || counted == 0) continue;
    grab.vertices.push_back(v);
    grab.weights.push_back(sum / static_cast<float>(counted));
  }
}

SculptStats sculpt(AdaptiveMesh& mesh, const FaceSet& domain, BrushTool tool,
                   const SculptInput& input, GrabRegion& grab, SculptScratch& scratch) {
  // note: a radius that is not a positive finite number selects nothing (the engine
  // boundary rejects it earlier; this keeps the operator total)
  if (!(input.radius_world > 0.0f) || !std::isfinite(input.radius_world)) return {};
  SculptPass pass(mesh, domain, input, scratch);
  return pass.run(tool, grab);
}

SculptStats sculpt(AdaptiveMesh& mesh, const FaceSet& domain, BrushTool tool,
                   const SculptInput& input, GrabRegion& grab) {
  SculptScratch scratch;
  return sculpt(mesh, domain, tool, input, grab, scratch);
}

}  // namespace sculpt::engine
