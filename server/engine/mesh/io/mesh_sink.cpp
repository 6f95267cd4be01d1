#include "engine/mesh/io/mesh_sink.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <string_view>
#include <utility>

#include "engine/mesh/invariants.h"
#include "engine/mesh/io/support.h"
#include "engine/mesh/mesh_io.h"

namespace sculpt::engine::io {
namespace {

bool has_repeat(const std::vector<std::int64_t>& idx) {
  if (idx.size() <= 16) {
    for (std::size_t a = 0; a < idx.size(); ++a)
      for (std::size_t b = a + 1; b < idx.size(); ++b)
        if (idx[a] == idx[b]) return true;
    return false;
  }
  std::vector<std::int64_t> sorted(idx);
  std::sort(sorted.begin(), sorted.end());
  return std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end();
}

std::string first_problem(const InvariantReport& report, std::string_view needle) {
  for (const std::string& p : report.problems)
    if (p.find(needle) != std::string::npos) return p;
  return report.summary();
}

}  // namespace

Status MeshSink::add_vertex(const Vec3& p) {
  if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2]))
    return invalid_argument("non-finite coordinate");
  if (points_.size() >= limits_.max_input_vertices)
    return resource_exhausted("more than " + std::to_string(limits_.max_input_vertices) +
                              " vertices (limit)");
  points_.push_back(p);
  return Status::ok();
}

Status MeshSink::add_face(const std::vector<std::int64_t>& idx) {
  const std::size_t n = idx.size();
  if (n < 3) return invalid_argument("face with " + std::to_string(n) + " vertices");
  if (n > kMaxPolygonVertices)
    return invalid_argument("face with " + std::to_string(n) + " vertices (more than " +
                            std::to_string(kMaxPolygonVertices) + ")");
  for (const std::int64_t i : idx) {
    if (i < 0 || i >= std::int64_t{std::numeric_limits<std::int32_t>::max()})
      return invalid_argument("vertex index " + std::to_string(i) + " out of range");
  }
  if (has_repeat(idx)) return invalid_argument("face with a repeated vertex");
  if (triangles_.size() + (n - 2) > limits_.max_input_faces)
    return resource_exhausted("more than " + std::to_string(limits_.max_input_faces) +
                              " faces (limit)");
  // fan from the first corner, as OpenMesh triangulates
  const auto face = static_cast<std::uint32_t>(n_faces_++);
  for (std::size_t k = 1; k + 1 < n; ++k) {
    triangles_.push_back({static_cast<std::uint32_t>(idx[0]), static_cast<std::uint32_t>(idx[k]),
                          static_cast<std::uint32_t>(idx[k + 1])});
    triangle_face_.push_back(face);
  }
  return Status::ok();
}

Status MeshSink::build(TriMesh& out, Unused unused, Geometry geometry) const {
  if (triangles_.empty()) return invalid_argument("no faces");
  const auto nv = static_cast<std::uint32_t>(points_.size());
  for (std::size_t t = 0; t < triangles_.size(); ++t) {
    for (const std::uint32_t v : triangles_[t]) {
      if (v >= nv)
        return invalid_argument("face " + std::to_string(triangle_face_[t]) + ": vertex index " +
                                std::to_string(v) + " out of range (" + std::to_string(nv) +
                                " vertices)");
    }
  }

  // before any grid or area is computed: coordinates whose extent overflows
  if (geometry == Geometry::kCheck) {
    if (Status s = check_extent(points_); !s) return s;
  }
  // in double, where the cross product of float differences is exact enough that only
  // coincident or collinear corners give zero
  for (std::size_t t = 0; geometry == Geometry::kCheck && t < triangles_.size(); ++t) {
    const Vec3& a = points_[triangles_[t][0]];
    const Vec3& b = points_[triangles_[t][1]];
    const Vec3& c = points_[triangles_[t][2]];
    double u[3], v[3];
    for (int k = 0; k < 3; ++k) {
      u[k] = static_cast<double>(b[k]) - a[k];
      v[k] = static_cast<double>(c[k]) - a[k];
    }
    const double nx = u[1] * v[2] - u[2] * v[1];
    const double ny = u[2] * v[0] - u[0] * v[2];
    const double nz = u[0] * v[1] - u[1] * v[0];
    if (nx == 0.0 && ny == 0.0 && nz == 0.0)
      return invalid_argument("face " + std::to_string(triangle_face_[t]) +
                              " has zero area (its corners coincide or are collinear)");
  }

  // note: isolated vertices are removed by renumbering before the mesh exists (stable,
  // deterministic), not by garbage_collection(), which would move the last vertices into
  // the holes and break file order
  constexpr std::uint32_t kUnused = ~std::uint32_t{0};
  std::vector<std::uint32_t> remap(nv, kUnused);
  for (const auto& t : triangles_)
    for (const std::uint32_t v : t) remap[v] = 0;
  std::uint32_t n_used = 0;
  for (std::uint32_t v = 0; v < nv; ++v) {
    if (remap[v] != kUnused)
      remap[v] = n_used++;
    else if (unused == Unused::kReject)
      return invalid_argument("vertex " + std::to_string(v) + " is used by no face");
  }

  TriMesh mesh;
  mesh.reserve(n_used, n_used + triangles_.size(), triangles_.size());
  // note: OpenMesh leaves new normals uninitialized; zero them (AdaptiveMesh computes them)
  for (std::uint32_t v = 0; v < nv; ++v)
    if (remap[v] != kUnused) mesh.set_normal(mesh.add_vertex(points_[v]), Vec3(0.0f));
  for (std::size_t t = 0; t < triangles_.size(); ++t) {
    const auto& tri = triangles_[t];
    const FaceHandle f = mesh.add_face(VertexHandle(static_cast<int>(remap[tri[0]])),
                                       VertexHandle(static_cast<int>(remap[tri[1]])),
                                       VertexHandle(static_cast<int>(remap[tri[2]])));
    if (!f.is_valid())
      return invalid_argument("non-manifold or inconsistently oriented input: face " +
                              std::to_string(triangle_face_[t]) +
                              " cannot be glued to its neighbours (an edge already has two "
                              "faces, or a neighbour runs the same way)");
  }

  // add_face allows a vertex whose faces form several fans, and two faces on the same
  // three vertices (back to back)
  const InvariantReport report = check_invariants(mesh);
  if (report.non_manifold_vertices > 0 || report.non_manifold_edges > 0)
    return invalid_argument("non-manifold input: " + first_problem(report, "non-manifold"));
  if (report.duplicate_faces > 0)
    return invalid_argument("duplicate faces: " + first_problem(report, "same vertices"));
  out = std::move(mesh);
  return Status::ok();
}

}  // namespace sculpt::engine::io
