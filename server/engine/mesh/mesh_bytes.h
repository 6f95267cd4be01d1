#pragma once
// Mesh bytes: the exact binary form of a mesh, for persistence (the session store keeps a
// session's base and its checkpoints in it):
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
//   AdaptiveMesh::export_mesh(), and decode_mesh_bytes's own output. For those the round
//   trip is exact: every connectivity array is identical, and
//   AdaptiveMesh(decode(encode(m))).fingerprint() == AdaptiveMesh(m).fingerprint();
// - a mesh whose topology was edited in place and then garbage-collected (AdaptiveMesh's
//   own mesh after compact()) has an edge numbering the format does not carry: it decodes
//   to the canonical numbering above, which differs. The guarantee for every m is then the
//   canonical form: decode(encode(m)) has the add_face numbering, encode(decode(encode(m)))
//   == encode(m) byte for byte, and decode(encode(decode(encode(m)))) is identical to
//   decode(encode(m)). A server restarting a session from a checkpoint is bit-identical with
//   the session only if the session itself continued from AdaptiveMesh(export_mesh())
//   (or from the decoded bytes) when the checkpoint was taken.

#include <string>
#include <string_view>

#include "engine/errors.h"
#include "engine/mesh/mesh_limits.h"
#include "engine/mesh/trimesh.h"

namespace sculpt::engine {

// Encodes `mesh` as mesh bytes.
// Precondition: `mesh` is compacted (no deleted elements; asserted in Debug builds; in
// Release deleted elements are skipped and the rest renumbered as export_mesh does), has
// at least one face, every vertex is used by a face, and counts fit in uint32, as every
// mesh the readers, the primitives and export_mesh return. A mesh without faces or with an
// unused vertex encodes, but decode_mesh_bytes rejects the bytes. Cost: linear; 12
// bytes per vertex and per face.
std::string encode_mesh_bytes(const TriMesh& mesh);

// Decodes mesh bytes (untrusted: the store's file may be corrupt or truncated) into
// `out`. Returns kInvalidArgument, `out` unchanged, with a message starting "mesh
// bytes: " for: fewer bytes than the header or than its counts need (truncated), bytes
// after the end, a bad magic, more than limits.max_input_vertices vertices or
// limits.max_input_faces faces (checked before anything is allocated), a checksum mismatch,
// a non-finite coordinate, a corner index >= V, a face repeating a vertex, no faces, a
// vertex no face uses, or topology read_mesh rejects (non-manifold, inconsistently oriented,
// duplicate faces). Geometry read_mesh refuses (a zero-area face, coordinates beyond
// kMaxCoordinate) is restored as stored: these bytes hold a mesh the engine already had, and
// a session stored by an earlier build must still restore. On success `out` is compacted,
// normals zero. Thread-safe; cost: linear.
Status decode_mesh_bytes(std::string_view bytes, TriMesh& out, const MeshLimits& limits = {});

}  // namespace sculpt::engine
