#pragma once
// Internal to engine/mesh/: what every reader produces and where every mesh read from
// outside is validated before it exists (mesh_io.h states the rules and the messages).

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "engine/errors.h"
#include "engine/mesh/mesh_limits.h"
#include "engine/mesh/trimesh.h"

namespace sculpt::engine::io {

// What every reader produces: positions, and faces fan-triangulated into index triples.
// Checks each vertex and face as it arrives; indices are checked against the vertex count
// at the end (a PLY file may list its faces first).
class MeshSink {
 public:
  explicit MeshSink(const MeshLimits& limits) : limits_(limits) {}

  void reserve(std::size_t n_vertices, std::size_t n_faces) {
    points_.reserve(n_vertices);
    triangles_.reserve(n_faces);
    triangle_face_.reserve(n_faces);
  }

  std::size_t n_vertices() const { return points_.size(); }
  std::size_t n_faces() const { return n_faces_; }

  // Appends vertex n_vertices(). kInvalidArgument for a non-finite coordinate,
  // kResourceExhausted past limits.max_input_vertices.
  Status add_vertex(const Vec3& p);

  // `idx`: 0-based vertex indices of one polygon, in file order; fan-triangulated from its
  // first corner. kInvalidArgument for fewer than 3 or more than kMaxPolygonVertices
  // corners, a negative or huge index or a repeated one; kResourceExhausted past
  // limits.max_input_faces triangles. Indices are checked against the vertex count by build().
  Status add_face(const std::vector<std::int64_t>& idx);

  enum class Unused { kRemove, kReject };

  // kCheck: refuse coordinates beyond +-kMaxCoordinate (check_extent) and zero-area
  // triangles ("face N has zero area", N the file's face number). kAsStored: mesh bytes
  // (mesh_bytes.h) hold a mesh the engine already had (a base an earlier build accepted, a
  // checkpoint); it comes back as it was, or a stored session could no longer restore.
  enum class Geometry { kCheck, kAsStored };

  // Builds the OpenMesh mesh: checks the geometry, drops unused vertices (or, with
  // Unused::kReject, refuses them), adds faces in file order, then checks the manifold
  // invariants OpenMesh's add_face does not enforce.
  Status build(TriMesh& out, Unused unused = Unused::kRemove,
               Geometry geometry = Geometry::kCheck) const;

 private:
  const MeshLimits& limits_;
  std::vector<Vec3> points_;
  std::vector<std::array<std::uint32_t, 3>> triangles_;
  std::vector<std::uint32_t> triangle_face_;  // file face number of each triangle
  std::size_t n_faces_ = 0;
};

}  // namespace sculpt::engine::io
