#include "engine/ops/relax.h"

#include <vector>

#include "engine/mesh/geometry.h"

namespace sculpt::engine {

RelaxStats relax(AdaptiveMesh& mesh, const FaceSet& domain, const RelaxOptions& options) {
  const TriMesh& m = mesh.mesh();
  RelaxStats stats;
  static thread_local std::vector<VertexHandle> vertices;
  static thread_local std::vector<Vec3> targets;
  interior_vertices(mesh, domain, vertices);
  for (int it = 0; it < options.iterations; ++it) {
    // note: targets from the old positions (Jacobi), applied in ascending handle order,
    // each move guarded against folding a face given the moves before it
    targets.resize(vertices.size());
    for (std::size_t i = 0; i < vertices.size(); ++i) {
      const VertexHandle v = vertices[i];
      const Vec3 p = m.point(v);
      Vec3 centroid(0.0f), normal(0.0f);
      int n = 0;
      for (auto h : m.voh_range(v)) {
        const Vec3 q = m.point(m.to_vertex_handle(h));
        centroid += q;
        ++n;
        const Vec3 r = m.point(m.to_vertex_handle(m.next_halfedge_handle(h)));
        normal += OpenMesh::cross(q - p, r - p);
      }
      if (n == 0) {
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
      targets[i] = p + delta * options.strength;
    }
    for (std::size_t i = 0; i < vertices.size(); ++i) {
      if (targets[i] == m.point(vertices[i])) continue;
      if (mesh.move_vertex_guarded(vertices[i], targets[i])) ++stats.vertices_moved;
    }
  }
  return stats;
}

}  // namespace sculpt::engine
