#include "engine/ops/domain.h"

#include <algorithm>

#include "engine/mesh/geometry.h"
#include "engine/mesh/surface_quality.h"

namespace sculpt::engine {

void select_sculpt_domain(AdaptiveMesh& mesh, const Vec3& center, float radius, FaceSet& out) {
  out.reset(mesh);
  mesh.faces_in_sphere(center, radius, out.faces);
  for (FaceHandle f : out.faces) mesh.set_face_mark(f, out.mark);
}

int select_subdivision_domain(AdaptiveMesh& mesh, const FaceSet& sculpt,
                              const DomainOptions& options, FaceSet& out) {
  const TriMesh& m = mesh.mesh();
  out.reset(mesh);
  for (FaceHandle f : sculpt.faces) out.insert(mesh, f);

  // the rim: vertices of the sculpt domain with a face outside it
  const std::uint32_t seen = mesh.new_mark();
  std::vector<VertexHandle> ring, next;
  for (FaceHandle f : sculpt.faces) {
    for (auto v : face_vertices(m, f)) {
      if (mesh.vertex_marked(v, seen)) continue;
      mesh.set_vertex_mark(v, seen);
      for (auto g : faces_around(m, v)) {
        if (!sculpt.contains(mesh, g)) {
          ring.push_back(v);
          break;
        }
      }
    }
  }
  // poles inside the sculpt domain are treated as well: walk the rim outward pole_rings
  // rings, collecting every vertex reached (domain vertices are already marked seen)
  std::vector<VertexHandle> candidates = ring;
  for (int r = 0; r < options.pole_rings; ++r) {
    next.clear();
    for (VertexHandle v : ring) {
      for (auto u : neighbours(m, v)) {
        if (mesh.vertex_marked(u, seen)) continue;
        mesh.set_vertex_mark(u, seen);
        next.push_back(u);
      }
    }
    candidates.insert(candidates.end(), next.begin(), next.end());
    ring.swap(next);
  }
  // interior domain vertices can be poles too
  // note: candidates are unique (marked once) and in traversal order, which is
  // deterministic; the result is sorted below
  const std::uint32_t listed = mesh.new_mark();
  for (VertexHandle v : candidates) mesh.set_vertex_mark(v, listed);
  for (FaceHandle f : sculpt.faces) {
    for (auto v : face_vertices(m, f)) {
      if (mesh.vertex_marked(v, listed)) continue;
      mesh.set_vertex_mark(v, listed);
      candidates.push_back(v);
    }
  }

  int poles = 0;
  for (VertexHandle v : candidates) {
    if (valence(m, v) <= options.pole_valence) continue;
    ++poles;
    for (auto f : faces_around(m, v)) out.insert(mesh, f);
  }
  std::sort(out.faces.begin(), out.faces.end());
  return poles;
}

void interior_vertices(AdaptiveMesh& mesh, const FaceSet& domain, std::vector<VertexHandle>& out) {
  const TriMesh& m = mesh.mesh();
  out.clear();
  const std::uint32_t seen = mesh.new_mark();
  for (FaceHandle f : domain.faces) {
    if (m.status(f).deleted()) continue;
    for (auto v : face_vertices(m, f)) {
      if (mesh.vertex_marked(v, seen)) continue;
      mesh.set_vertex_mark(v, seen);
      if (m.is_boundary(v)) continue;
      bool inside = true;
      for (auto g : faces_around(m, v)) {
        if (!domain.contains(mesh, g)) {
          inside = false;
          break;
        }
      }
      if (inside) out.push_back(v);
    }
  }
}

void crossing_pairs(const AdaptiveMesh& mesh, const std::vector<FaceHandle>& faces,
                    CrossingScratch& scratch,
                    std::vector<std::pair<FaceHandle, FaceHandle>>& pairs) {
  const TriMesh& m = mesh.mesh();
  std::vector<FaceHandle>& near = scratch.near;
  pairs.clear();
  near.clear();
  Aabb box;
  for (const FaceHandle f : faces)
    for (const VertexHandle v : face_vertices(m, f)) box.expand(m.point(v));
  if (box.empty()) return;
  // note: a face meeting one of them has a point in their box, so in the ball around it
  const float reach = box.extent().norm() * 0.5f;
  mesh.faces_in_sphere(box.center(), reach * 1.0001f + 1e-6f, near);
  intersecting_pairs_between(m, faces, near, scratch.pairs, pairs);
  for (auto& [f, g] : pairs)
    if (g < f) std::swap(f, g);
}

}  // namespace sculpt::engine
