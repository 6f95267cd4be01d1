#include "engine/ops/relax.h"

#include <algorithm>
#include <utility>
#include <vector>

#include "engine/mesh/geometry.h"
#include "engine/mesh/surface_quality.h"

namespace sculpt::engine {

namespace {

constexpr float kSettled2 = 1e-6f;    // (1e-3)^2
constexpr float kPleatCosine = 0.5f;  // cos(60 degrees)

// Every face around `v`, with `v` at `p`, has an incircle radius within `threshold` or no
// larger than it had.
bool keeps_detail(const TriMesh& m, VertexHandle v, const Vec3& p, float threshold) {
  const Vec3 old = m.point(v);
  for (HalfedgeHandle h : outgoing(m, v)) {
    if (!m.face_handle(h).is_valid()) continue;
    const Vec3 a = m.point(m.to_vertex_handle(h));
    const Vec3 b = m.point(m.to_vertex_handle(m.next_halfedge_handle(h)));
    const float r = incircle_radius(p, a, b);
    if (r > threshold && r > incircle_radius(old, a, b)) return false;
  }
  return true;
}

// Puts back where they were before relaxation (scratch.start, ascending by handle index)
// the relaxed vertices of every pair of faces that intersect now and did not before, and
// then any relaxed vertex whose faces fold next to one put back, until no such pair is
// left. The fold guard compares a face with its neighbours only: on a surface the brush
// has pleated, sliding vertices along it can push a face through one two rings away.
// Each round puts back at least one vertex, and all back is the surface before.
void untangle(AdaptiveMesh& mesh, RelaxScratch& scratch) {
  const TriMesh& m = mesh.mesh();
  const std::vector<std::pair<int, Vec3>>& start = scratch.start;
  std::vector<FaceHandle>& faces = scratch.faces;
  std::vector<std::pair<FaceHandle, FaceHandle>>& pairs = scratch.pairs;
  std::vector<std::pair<FaceHandle, FaceHandle>>& crossed_before = scratch.crossed_before;
  crossed_before.clear();
  const auto start_of = [&](VertexHandle v) -> const Vec3* {
    const auto it =
        std::lower_bound(start.begin(), start.end(), v.idx(),
                         [](const std::pair<int, Vec3>& a, int b) { return a.first < b; });
    return it != start.end() && it->first == v.idx() ? &it->second : nullptr;
  };
  const auto before = [&](VertexHandle v) {
    const Vec3* p = start_of(v);
    return p != nullptr ? *p : m.point(v);
  };
  for (;;) {
    faces.clear();
    for (const auto& [i, p] : start) {
      const VertexHandle v(i);
      if (m.point(v) == p) continue;
      for (const FaceHandle f : faces_around(m, v)) faces.push_back(f);
    }
    if (faces.empty()) return;
    std::sort(faces.begin(), faces.end());
    faces.erase(std::unique(faces.begin(), faces.end()), faces.end());
    crossing_pairs(mesh, faces, scratch.crossing, pairs);
    std::size_t put_back = 0;
    for (const auto& key : pairs) {
      if (std::find(crossed_before.begin(), crossed_before.end(), key) != crossed_before.end())
        continue;
      if (faces_intersect_at(m, key.first, key.second, before)) {
        crossed_before.push_back(key);
        continue;
      }
      for (const FaceHandle f : {key.first, key.second})
        for (const VertexHandle v : face_vertices(m, f)) {
          const Vec3* p = start_of(v);
          if (p == nullptr || m.point(v) == *p) continue;
          mesh.move_vertex(v, *p);
          ++put_back;
        }
    }
    if (put_back == 0) return;
    for (bool again = true; again;) {
      again = false;
      for (const auto& [i, p] : start) {
        const VertexHandle v(i);
        if (m.point(v) == p || mesh.move_keeps_surface(v, m.point(v))) continue;
        mesh.move_vertex(v, p);
        again = true;
      }
    }
  }
}

}  // namespace

RelaxStats relax(AdaptiveMesh& mesh, const FaceSet& domain, float detail,
                 const RelaxOptions& options, RelaxScratch& scratch) {
  const TriMesh& m = mesh.mesh();
  const float threshold = incircle_threshold(detail);
  RelaxStats stats;
  std::vector<VertexHandle>& vertices = scratch.vertices;
  std::vector<Vec3>& targets = scratch.targets;
  std::vector<std::pair<int, Vec3>>& start = scratch.start;
  interior_vertices(mesh, domain, vertices);
  bool pleated = false;  // some edge around a relaxed vertex bends more than 60 degrees
  start.clear();
  for (const VertexHandle v : vertices) start.emplace_back(v.idx(), m.point(v));
  std::sort(start.begin(), start.end(),
            [](const std::pair<int, Vec3>& a, const std::pair<int, Vec3>& b) {
              return a.first < b.first;
            });
  for (int it = 0; it < options.iterations; ++it) {
    // note: targets from the old positions (Jacobi), applied in domain order, each move
    // guarded (against folds and the detail size) given the moves before it
    targets.resize(vertices.size());
    for (std::size_t i = 0; i < vertices.size(); ++i) {
      const VertexHandle v = vertices[i];
      const Vec3 p = m.point(v);
      Vec3 centroid(0.0f), normal(0.0f), first_face(0.0f), previous_face(0.0f);
      float spread2 = 0.0f;  // summed squared distance to the ring
      int n = 0;
      bool crease = false;
      for (auto h : outgoing(m, v)) {
        const Vec3 q = m.point(m.to_vertex_handle(h));
        centroid += q;
        spread2 += (q - p).sqrnorm();
        ++n;
        const Vec3 r = m.point(m.to_vertex_handle(m.next_halfedge_handle(h)));
        const Vec3 face = OpenMesh::cross(q - p, r - p);
        normal += face;
        // note: a vertex on a crease or a corner (kCreaseCosine) stays put: a tangential move
        // would cut the crease or round the corner; consecutive faces share an edge of v
        const float face_len = face.norm();
        const Vec3 unit = face_len > 0.0f ? face / face_len : Vec3(0.0f);
        if (n > 1 && OpenMesh::dot(unit, previous_face) < kCreaseCosine) crease = true;
        if (n > 1 && OpenMesh::dot(unit, previous_face) < kPleatCosine) pleated = true;
        if (n == 1) first_face = unit;
        previous_face = unit;
      }
      if (n > 1 && OpenMesh::dot(first_face, previous_face) < kCreaseCosine) crease = true;
      if (n > 1 && OpenMesh::dot(first_face, previous_face) < kPleatCosine) pleated = true;
      if (n == 0 || crease) {
        targets[i] = p;
        continue;
      }
      centroid /= static_cast<float>(n);
      Vec3 delta = centroid - p;
      const float len = normal.norm();
      if (len > 0.0f) {
        normal /= len;
        delta -= normal * OpenMesh::dot(normal, delta);  // tangential part only
      }
      // note: a settled vertex (step under a thousandth of its ring's size) stays put; it
      // would cost a guarded move, a journal entry and a normal update for nothing
      const Vec3 step = delta * options.strength;
      const bool settled = step.sqrnorm() * static_cast<float>(n) < kSettled2 * spread2;
      targets[i] = settled ? p : p + step;
    }
    for (std::size_t i = 0; i < vertices.size(); ++i) {
      const VertexHandle v = vertices[i];
      const Vec3 from = m.point(v);
      Vec3 step = targets[i] - from;
      if (step == Vec3(0.0f)) continue;
      for (int attempt = 0; attempt < 3; ++attempt, step *= 0.5f) {
        const Vec3 p = from + step;
        if (!mesh.move_keeps_surface(v, p) || !keeps_detail(m, v, p, threshold)) continue;
        mesh.move_vertex(v, p);
        ++stats.vertices_moved;
        break;
      }
    }
  }
  // note: only a surface that bends sharply somewhere in the domain can be pleated; a smooth
  // one skips the crossing check (most of relaxation's cost otherwise)
  if (pleated) untangle(mesh, scratch);
  return stats;
}

RelaxStats relax(AdaptiveMesh& mesh, const FaceSet& domain, float detail,
                 const RelaxOptions& options) {
  RelaxScratch scratch;
  return relax(mesh, domain, detail, options, scratch);
}

}  // namespace sculpt::engine
