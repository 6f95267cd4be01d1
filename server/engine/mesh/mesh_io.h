#pragma once
// Meshes in and out: OBJ, PLY and OFF files (chosen by the file extension, case-insensitive)
// or bytes in memory (uploads and exports), index arrays (meshes decoded from Draco), and
// the exact mesh bytes for persistence (declared in mesh_bytes.h, included here).
// Everything that reads validates the mesh at the engine boundary (STYLE.md, "Errors in
// three layers"), so an AdaptiveMesh is only ever built from a 2-manifold triangle mesh
// (closed or open) with finite coordinates.
//
// note: files are parsed by the strict readers in io/ (one file per format: obj, off, ply),
// not OpenMesh's, because OpenMesh 9's readers hang on truncated headers (OFF, PLY), size
// their allocations from unchecked header counts, and silently accept truncated files and
// `nan` tokens. The mesh is then built with OpenMesh's add_face, one face at a time in
// input order (io/mesh_sink.h). Writing uses the writers in io/ too (memory output); their
// bytes are those OpenMesh 9's writers produce on a stream at precision 9, as write_mesh
// used to call them (the tests compare them).

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>

#include "engine/errors.h"
#include "engine/mesh/mesh_bytes.h"  // the exact format, for callers of this umbrella
#include "engine/mesh/mesh_limits.h"
#include "engine/mesh/trimesh.h"

namespace sculpt::engine {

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
//                      a coordinate beyond +-kMaxCoordinate (check_extent: "mesh extent
//                      ..."); a triangle of zero area ("face N has zero area": its corners
//                      coincide or are collinear; no normal, no incircle, nothing the
//                      engine can refine); non-manifold or inconsistently oriented input
//                      ("non-manifold ..."); duplicate faces. Messages start with the path,
//                      and give the line (text formats) or the element number;
//   kResourceExhausted more than limits.max_input_faces triangles,
//                      limits.max_input_vertices vertices or limits.max_file_bytes bytes.
// Folded faces are accepted: they are geometry, not topology.
// On any error `out` is unchanged (the mesh is built in a temporary). On success `out` is
// compacted (no deleted elements) and handles follow file order.
// Thread-safe; cost: linear in the file size.
Status read_mesh(const std::string& path, TriMesh& out, const MeshLimits& limits = {});

// The formats read_mesh_data and write_mesh_data take (read_mesh and write_mesh choose one
// by the file extension).
enum class MeshFormat { kObj, kPly, kOff };

// Reads a mesh file's bytes (an upload) in `format` into `out`: exactly what read_mesh does
// after loading the file, with the same formats, validation, codes and messages; messages
// start with `name` where read_mesh's start with the path ("upload:12: malformed ...").
// limits.max_file_bytes applies to bytes.size() (kResourceExhausted, nothing parsed); a
// `format` outside the enum is kInvalidArgument. On any error `out` is unchanged. Thread-safe;
// cost: linear in bytes.size().
Status read_mesh_data(std::string_view bytes, MeshFormat format, const std::string& name,
                      TriMesh& out, const MeshLimits& limits = {});

// Builds `out` from index arrays (a mesh decoded from Draco, codec/mesh_codec.h): vertex i
// at positions_xyz[3i..3i+2], triangle j on vertices indices[3j..3j+2] (counter-clockwise
// seen from outside). Validated as read_mesh validates a file: sizes that are not multiples
// of 3, no faces, a non-finite coordinate, an index >= the vertex count, a triangle that
// repeats a vertex, non-manifold or inconsistently oriented input, duplicate faces ->
// kInvalidArgument; more than limits.max_input_vertices vertices or limits.max_input_faces
// triangles -> kResourceExhausted (checked before anything is allocated). Messages start
// with `name` and give the vertex or face number. Vertices no triangle uses are removed; the
// others keep their order, and faces keep theirs (face j's corners are indices[3j..3j+2]
// from its halfedge). On any error `out` is unchanged; on success it is compacted, normals zero.
// Thread-safe; cost: linear in the input.
Status build_mesh(std::span<const float> positions_xyz, std::span<const std::uint32_t> indices,
                  const std::string& name, TriMesh& out, const MeshLimits& limits = {});

// kInvalidArgument when a coordinate of `points` lies beyond +-kMaxCoordinate (mesh_limits.h),
// naming the bounding box's extent on that axis: "mesh extent 6e+38 along x (-3e+38 ..
// 3e+38) is beyond the limit: every coordinate must lie within +-1e+09". Every reader runs
// it before the mesh exists; a caller that builds a mesh itself (a primitive placed with
// @x,y,z) runs it on the result. Precondition: the points are finite.
Status check_extent(std::span<const Vec3> points);

// Writes the positions and faces of `mesh` to `path`, the format chosen by the extension:
// the bytes of write_mesh_data below. Overwrites an existing file.
// Precondition: `mesh` has no deleted elements (compact it first); a mesh with deleted
// elements is rejected with kFailedPrecondition before anything is written.
// Returns kInvalidArgument for an unsupported extension, kNotFound when the file cannot
// be created ("cannot open P for writing: why"), kInvalidArgument when writing fails (the
// partial file is removed). Thread-safe.
Status write_mesh(const std::string& path, const TriMesh& mesh);

// Writes the positions and faces of `mesh` in `format` into `out` (replacing it), vertices
// and faces in handle order, each face's corners from its halfedge (fv_range order):
//   kObj  "# V vertices, F faces", then `v x y z` and `f a b c` (1-based) lines;
//   kPly  binary little-endian: `vertex` (float x, y, z), `face` (list uchar int
//         vertex_indices);
//   kOff  "OFF", "V F 0", then `x y z` and `3 a b c` lines.
// Text coordinates have 9 significant digits, so float positions round-trip exactly
// through read_mesh_data (binary PLY is exact anyway). Vertex normals are not written.
// These are byte for byte the files OpenMesh 9's writers make of the same mesh.
// Precondition: no deleted elements; otherwise kFailedPrecondition ("mesh has deleted
// elements; compact it first") and `out` is unchanged (kInvalidArgument for a `format`
// outside the enum). Thread-safe; cost: linear.
Status write_mesh_data(const TriMesh& mesh, MeshFormat format, std::string& out);

}  // namespace sculpt::engine
