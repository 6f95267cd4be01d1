#pragma once
// Meshes in and out: OBJ, PLY and OFF files (chosen by the file extension, case-insensitive)
// or bytes in memory (uploads and exports), index arrays (meshes decoded from Draco), and
// an exact binary snapshot for persistence. Everything that reads validates the mesh at the
// engine boundary (STYLE.md, "Errors in three layers"), so an AdaptiveMesh is only ever
// built from a 2-manifold triangle mesh (closed or open) with finite coordinates.
//
// note: files are parsed by the strict readers in mesh_io.cpp, not OpenMesh's, because
// OpenMesh 9's readers hang on truncated headers (OFF, PLY), size their allocations from
// unchecked header counts, and silently accept truncated files and `nan` tokens. The mesh
// is then built with OpenMesh's add_face, one face at a time in input order. Writing uses
// the writers in mesh_io.cpp too (memory output); their bytes are those OpenMesh 9's
// writers produce on a stream at precision 9, as write_mesh used to call them (the tests
// compare them).

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>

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
// kInvalidArgument; more than limits.max_vertices vertices or limits.max_faces triangles ->
// kResourceExhausted (checked before anything is allocated). Messages start with `name` and
// give the vertex or face number. Vertices no triangle uses are removed; the others keep
// their order, and faces keep theirs (face j's corners are indices[3j..3j+2] from its
// halfedge). On any error `out` is unchanged; on success it is compacted, normals zero.
// Thread-safe; cost: linear in the input.
Status build_mesh(std::span<const float> positions_xyz, std::span<const std::uint32_t> indices,
                  const std::string& name, TriMesh& out, const MeshLimits& limits = {});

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

// --- snapshots ---------------------------------------------------------------------------
//
// An exact binary form of a mesh, for persistence (the session store keeps these bytes):
//   "SCLPMSH1"                          8 bytes, the magic
//   V, F                                uint32 little-endian each
//   V x (x, y, z)                       float32 bit patterns, little-endian
//   F x (a, b, c)                       uint32 little-endian: the face's corners in the
//                                       order face_vertices() walks them from its halfedge
//   checksum                            uint64 little-endian: FNV-1a 64 of every byte before
// 16 + 12 V + 12 F + 8 bytes in all. Normals are not stored (AdaptiveMesh computes them).
//
// What a round trip keeps (decode(encode(m)) against m, m compacted):
// - always: the vertex count and order with bit-identical positions, the face count and
//   order, and each face's corners in order from its halfedge (so halfedge_handle(f)
//   points the same way);
// - the edge and halfedge numbering, each vertex's outgoing halfedge and the boundary
//   links are those OpenMesh's add_face makes when the faces are added in order. That is
//   exactly m's own numbering when m was built that way: every mesh read_mesh,
//   read_mesh_data, build_mesh and the primitives (mesh/primitives.h) return,
//   AdaptiveMesh::export_mesh(), and decode_mesh_snapshot's own output. For those the round
//   trip is exact: every connectivity array is identical, and
//   AdaptiveMesh(decode(encode(m))).fingerprint() == AdaptiveMesh(m).fingerprint();
// - a mesh whose topology was edited in place and then garbage-collected (AdaptiveMesh's
//   own mesh after compact()) has an edge numbering the format does not carry: it decodes
//   to the canonical numbering above, which differs. The guarantee for every m is then the
//   canonical form: decode(encode(m)) has the add_face numbering, encode(decode(encode(m)))
//   == encode(m) byte for byte, and decode(encode(decode(encode(m)))) is identical to
//   decode(encode(m)). A server restarting a session from a snapshot is bit-identical with
//   the session only if the session itself continued from AdaptiveMesh(export_mesh())
//   (or from the decoded snapshot) when the snapshot was taken.

// Encodes `mesh` as a snapshot.
// Precondition: `mesh` is compacted (no deleted elements; asserted in Debug builds; in
// Release deleted elements are skipped and the rest renumbered as export_mesh does), has
// at least one face, every vertex is used by a face, and counts fit in uint32, as every
// mesh the readers, the primitives and export_mesh return. A mesh without faces or with an
// unused vertex encodes, but decode_mesh_snapshot rejects the bytes. Cost: linear; 12
// bytes per vertex and per face.
std::string encode_mesh_snapshot(const TriMesh& mesh);

// Decodes snapshot bytes (untrusted: the store's file may be corrupt or truncated) into
// `out`. Returns kInvalidArgument, `out` unchanged, with a message starting "mesh
// snapshot: " for: fewer bytes than the header or than its counts need (truncated), bytes
// after the end, a bad magic, more than limits.max_vertices vertices or limits.max_faces
// faces (checked before anything is allocated), a checksum mismatch, a non-finite
// coordinate, a corner index >= V, a face repeating a vertex, no faces, a vertex no face
// uses, or topology read_mesh rejects (non-manifold, inconsistently oriented, duplicate
// faces). On success `out` is compacted, normals zero. Thread-safe; cost: linear.
Status decode_mesh_snapshot(std::string_view bytes, TriMesh& out, const MeshLimits& limits = {});

}  // namespace sculpt::engine
