#pragma once
// The record of one edit (a stroke): raw before/after images of the OpenMesh array entries
// it touched, plus the chunks it changed. Built by AdaptiveMesh's gateway, kept by History
// (in stack order) and SharedHistory (also out of it, engine/history.h).

#include <cstddef>
#include <cstdint>
#include <vector>

#include "engine/mesh/geometry.h"
#include "engine/mesh/trimesh.h"
#include "engine/spatial/chunk_index.h"

namespace sculpt::engine {

struct VertexImage {
  int idx;
  TriMesh::Vertex item;
  Vec3 point, normal;
  unsigned status;
  // puts the image back into `m` (undo, redo, in stack order or in place)
  void write_to(TriMesh& m) const {
    const VertexHandle v(idx);
    m.vertex(v) = item;
    m.set_point(v, point);
    m.set_normal(v, normal);
    m.status(v).set_bits(status);
  }
};
struct EdgeImage {
  int idx;
  TriMesh::Edge item;
  unsigned status, h0_status, h1_status;
  void write_to(TriMesh& m) const {
    const EdgeHandle e(idx);
    m.edge(e) = item;
    m.status(e).set_bits(status);
    m.status(m.halfedge_handle(e, 0)).set_bits(h0_status);
    m.status(m.halfedge_handle(e, 1)).set_bits(h1_status);
  }
};
struct FaceImage {
  int idx;
  TriMesh::Face item;
  unsigned status;
  ChunkId chunk;
};
struct ChunkImage {
  ChunkId id;
  bool alive;
  std::vector<FaceHandle> faces;
  std::size_t live_faces;
  Aabb bounds;
};

// One side (before or after) of an edit.
struct Images {
  std::vector<VertexImage> vertices;
  std::vector<EdgeImage> edges;
  std::vector<FaceImage> faces;
  std::vector<ChunkImage> chunks;
  std::size_t n_vertices = 0, n_edges = 0, n_faces = 0;  // array sizes
  std::size_t n_live_faces = 0, n_live_vertices = 0;

  std::size_t bytes() const {
    std::size_t b = sizeof(*this) + vertices.capacity() * sizeof(VertexImage) +
                    edges.capacity() * sizeof(EdgeImage) + faces.capacity() * sizeof(FaceImage) +
                    chunks.capacity() * sizeof(ChunkImage);
    for (const auto& c : chunks) b += c.faces.capacity() * sizeof(FaceHandle);
    return b;
  }
  bool empty() const {
    return vertices.empty() && edges.empty() && faces.empty() && chunks.empty();
  }
};

class AdaptiveMesh;

struct EditRecord {
  Images before;
  Images after;  // captured by the first undo
  bool has_after = false;
  // Set by SharedHistory when the edit closes, one per before-image: kKept when the edit left
  // the element as it found it (it only recorded it, e.g. the star of a collapse), kMoved for
  // a face it only moved to another chunk; kChanged otherwise. Empty: all changed.
  enum Touch : std::uint8_t { kChanged = 0, kKept = 1, kMoved = 2 };
  std::vector<std::uint8_t> vertex_touch, edge_touch, face_touch;
  std::size_t bytes() const { return before.bytes() + after.bytes(); }
  // True when the edit changed nothing (no element touched, nothing appended).
  bool is_noop() const { return before.empty(); }

  // Out of stack order (defined in engine/history.cpp, which decides when it is sound):
  // undo or redo `record` on a mesh that later edits changed elsewhere. Preconditions: every
  // element the record touched or appended holds the value the edit left (undo) or its undo
  // left (redo), and `record.after`'s sizes and live counts were set when the edit closed.
  // Writes only the elements it changed (a kMoved face: its chunk, when it is still in the
  // chunk the edit put it in / took it from); the edit's appended elements stay in place,
  // marked deleted by undo and written back by redo, so no later edit ever takes their
  // slots (handles stay stable); live counts move by the edit's own difference; the chunks
  // the edit touched are rebuilt from their faces' chunk ids (bounds refit, marked dirty),
  // and the chunks around every written vertex are grown to contain it and marked dirty.
  static void undo_in_place(EditRecord& record, AdaptiveMesh& mesh);
  static void redo_in_place(EditRecord& record, AdaptiveMesh& mesh);

 private:
  // the members of `chunks` (ids, any order, repeats allowed) rebuilt from the chunk ids of
  // the live faces among their members and the record's faces
  static void rebuild_chunks(const EditRecord& record, AdaptiveMesh& mesh,
                             std::vector<ChunkId> chunks);
  // the chunks around vertex `idx` contain it and are dirty
  static void cover_vertex(AdaptiveMesh& mesh, int idx);
};

}  // namespace sculpt::engine
