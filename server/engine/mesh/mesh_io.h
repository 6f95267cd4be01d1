#pragma once
// Mesh files in and out: OBJ, PLY and OFF, chosen by the file extension (case-insensitive).
// Reading validates the mesh at the engine boundary (STYLE.md, "Errors in three layers"),
// so an AdaptiveMesh is only ever built from a 2-manifold triangle mesh (closed or open)
// with finite coordinates.
//
// note: files are parsed by the strict readers in mesh_io.cpp, not OpenMesh's, because
// OpenMesh 9's readers hang on truncated headers (OFF, PLY), size their allocations from
// unchecked header counts, and silently accept truncated files and `nan` tokens. The mesh
// is then built with OpenMesh's add_face. Writing uses OpenMesh's writers (trusted data).

#include <cstddef>
#include <cstdint>
#include <string>

#include "engine/errors.h"
#include "engine/mesh/trimesh.h"

namespace sculpt::engine {

struct MeshLimits {
  // more triangles than this (after fan-triangulating polygons) -> kResourceExhausted
  std::size_t max_faces = 20'000'000;
  // more vertices than this (used or not) -> kResourceExhausted
  std::size_t max_vertices = 60'000'000;
  // a larger file is rejected before it is read (the whole file is read into memory)
  std::uint64_t max_file_bytes = std::uint64_t{4} << 30;
};

// Reads the mesh at `path` into `out`. Formats:
//   .obj  `v x y z [...]` and `f a[/t[/n]] b c ...` (1-based, negative = relative); every
//         other statement (vt, vn, g, o, s, usemtl, mtllib, l, ...) is ignored;
//   .ply  ascii, binary_little_endian or binary_big_endian: a `vertex` element with scalar
//         x, y, z and a `face` element with a list `vertex_indices` (or `vertex_index`);
//         other elements and properties are skipped;
//   .off  ascii OFF (also COFF/NOFF/CNOFF: extra per-vertex values are ignored); binary
//         OFF is not supported.
// Only positions are read; vertex normals are set to zero, for AdaptiveMesh to compute.
// Polygons (up to 1024 corners) are fan-triangulated. Vertices no face uses are removed;
// the survivors keep their file order, and faces keep theirs.
// Returns:
//   kNotFound          the file does not exist or cannot be opened ("cannot open P: why");
//   kInvalidArgument   unsupported extension; a malformed or truncated file (fewer
//                      elements than its header declares, a cut-off line, trailing
//                      garbage); no faces; a non-finite coordinate; a face with fewer than
//                      3, more than 1024, out-of-range or repeated vertex indices;
//                      non-manifold or inconsistently oriented input ("non-manifold ...");
//                      duplicate faces. Messages start with the path, and give the line
//                      (text formats) or the element number;
//   kResourceExhausted more than limits.max_faces triangles, limits.max_vertices vertices
//                      or limits.max_file_bytes bytes.
// Degenerate (zero-area) or folded faces are accepted: they are geometry, not topology.
// On any error `out` is unchanged (the mesh is built in a temporary). On success `out` is
// compacted (no deleted elements) and handles follow file order.
// Thread-safe; cost: linear in the file size.
Status read_mesh(const std::string& path, TriMesh& out, const MeshLimits& limits = {});

// Writes the positions and faces of `mesh` to `path`, the format chosen by the extension:
// .obj and .off as text with 9 significant digits (float positions round-trip exactly),
// .ply as binary little-endian (exact). Vertex normals are not written. Overwrites an
// existing file.
// Precondition: `mesh` has no deleted elements (compact it first: OpenMesh's writers emit
// every array slot); a mesh with deleted elements is rejected with kFailedPrecondition
// before anything is written.
// Returns kInvalidArgument for an unsupported extension, kNotFound when the file cannot
// be created ("cannot open P for writing: why"), kInvalidArgument when writing fails.
// Thread-safe (OpenMesh's writers are shared singletons; calls are serialized).
Status write_mesh(const std::string& path, const TriMesh& mesh);

}  // namespace sculpt::engine
