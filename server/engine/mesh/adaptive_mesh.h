#pragma once
// AdaptiveMesh: the OpenMesh triangle mesh of a sculpting session together with its chunk
// partition (spatial/), its vertex normals, the set of chunks changed since the last drain,
// and the edit journal that makes every stroke undoable.
//
// One gateway changes the mesh (STYLE.md): split_edge, collapse_edge, flip_edge and
// move_vertex are the only callers of OpenMesh's mutators. Each keeps chunk membership and
// bounds current, marks the touched chunks dirty, marks normals stale and records the
// before-image of every element it touches into the open edit, so undo restores the arrays
// bit-identically with work proportional to what the stroke touched.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "engine/mesh/geometry.h"
#include "engine/mesh/trimesh.h"
#include "engine/spatial/chunk_index.h"

namespace sculpt::engine {

struct ChunkOptions {
  std::size_t max_faces_per_chunk = 512;  // a chunk above this splits in two (median of centroids)
  std::size_t min_faces_per_chunk = 64;   // a chunk below this merges into a neighbour
};

// What split_edge created: the new vertex, the faces added (one per non-boundary side) and
// the "connection" edges from the new vertex to the opposite corners (the edges a 1:4
// split flips).
struct SplitResult {
  VertexHandle vertex;
  FaceHandle parent_faces[2];  // the faces that were split (invalid on a boundary side)
  FaceHandle new_faces[2];     // new_faces[i] was cut from parent_faces[i]
  EdgeHandle connection_edges[2];
};

struct RayHit {
  FaceHandle face;
  float t = 0.0f;  // ray parameter of the hit
  Vec3 point{0.0f};
  Vec3 normal{0.0f};  // unit face normal, facing the ray origin
};

// The chunks changed since the last drain. A chunk id appears in at most one list.
struct ChunkChanges {
  std::vector<ChunkId> updated;  // alive chunks whose faces, positions or normals changed
  std::vector<ChunkId> removed;  // chunks that no longer exist
};

// The geometry of one chunk as flat arrays, for the codec: each live face's corners index
// the chunk's own vertex list (a vertex shared with another chunk is listed in both).
struct ChunkGeometry {
  ChunkId id = kNoChunk;
  std::uint64_t version = 0;
  std::vector<float> positions;           // xyz per vertex
  std::vector<float> normals;             // xyz per vertex (unit)
  std::vector<std::uint32_t> vertex_ids;  // the vertex's handle index (stable until compact())
  std::vector<std::uint32_t> indices;     // 3 per face, in the face's orientation
};

// Before- and after-images of everything one edit touched (see AdaptiveMesh::begin_edit).
struct EditRecord;

class AdaptiveMesh {
 public:
  // Takes a triangle mesh (closed or open 2-manifold; validated by the caller, see
  // mesh_io.h), computes vertex normals and partitions it into chunks.
  explicit AdaptiveMesh(TriMesh mesh, ChunkOptions options = {});
  AdaptiveMesh(AdaptiveMesh&&) noexcept;
  AdaptiveMesh& operator=(AdaptiveMesh&&) noexcept;
  ~AdaptiveMesh();

  const TriMesh& mesh() const { return *mesh_; }
  const ChunkIndex& chunks() const { return chunks_; }
  const ChunkOptions& chunk_options() const { return chunk_options_; }

  std::size_t n_live_faces() const { return n_live_faces_; }
  std::size_t n_live_vertices() const { return n_live_vertices_; }
  ChunkId chunk_of(FaceHandle f) const { return mesh_->property(chunk_prop_, f); }

  // --- the gateway -------------------------------------------------------------------
  // Splits edge `e` at `p`: +1 vertex, +1 face per non-boundary side. The new faces join
  // their parent's chunk and inherit its face mark. Always succeeds on a live edge.
  SplitResult split_edge(EdgeHandle e, const Vec3& p);

  // Collapses halfedge `h` (its from-vertex into its to-vertex) and moves the survivor to
  // `p`. Returns false and changes nothing when the collapse would break the link
  // condition (non-manifold result) or touch a boundary vertex; geometric checks (flips)
  // are the caller's (decimate.cpp). Invalidates the removed vertex, 3 edges and 2 faces.
  bool collapse_edge(HalfedgeHandle h, const Vec3& p);
  bool is_collapse_ok(HalfedgeHandle h) const;

  // Flips interior edge `e`. Returns false and changes nothing when the flipped edge
  // already exists or `e` is on the boundary.
  bool flip_edge(EdgeHandle e);

  // True when flipping `e` gives two non-degenerate faces that fold neither against each
  // other nor against the faces across the quad's outer edges.
  bool flip_keeps_surface(EdgeHandle e) const;

  // Moves vertex `v` to `p`.
  void move_vertex(VertexHandle v, const Vec3& p);

  // True when `v` at `p` leaves every incident face non-degenerate (height above 1e-4 of
  // its longest edge) and folded against none of its neighbours (normals more than 120
  // degrees apart): the local form of the no-flipped-triangles invariant.
  bool move_keeps_surface(VertexHandle v, const Vec3& p) const;

  // Moves `v` toward `p` as far as the surface allows: the whole step, else half, else a
  // quarter. Returns false (and leaves `v`) when even a quarter step would fold a face.
  bool move_vertex_guarded(VertexHandle v, const Vec3& p);

  // Recomputes the normals marked stale by the gateway (area-weighted face normals).
  void refresh_normals();

  // Splits chunks that grew past max_faces_per_chunk and merges those below
  // min_faces_per_chunk; touches only chunks changed since the last call.
  void rebalance_chunks();

  // --- queries -----------------------------------------------------------------------
  // Appends every live face with any part inside the ball (center, radius) to `out`, in
  // ascending handle order. Cost follows the chunks the ball touches.
  void faces_in_sphere(const Vec3& center, float radius, std::vector<FaceHandle>& out) const;

  // First hit of the ray (origin, direction), if any.
  std::optional<RayHit> pick(const Vec3& origin, const Vec3& direction) const;

  // Area-weighted unit normal of the faces around `v` from current positions (zero for
  // an isolated vertex).
  Vec3 compute_vertex_normal(VertexHandle v) const;

  // --- scratch marks (not part of the mesh state; never undone) ------------------------
  // A fresh mark value; elements carry one mark each, so a set is "elements whose mark
  // equals m". New faces made by split_edge inherit their parent's face mark.
  std::uint32_t new_mark() { return ++mark_counter_; }
  void set_face_mark(FaceHandle f, std::uint32_t m) { mesh_->property(face_mark_prop_, f) = m; }
  bool face_marked(FaceHandle f, std::uint32_t m) const {
    return mesh_->property(face_mark_prop_, f) == m;
  }
  void set_vertex_mark(VertexHandle v, std::uint32_t m) {
    mesh_->property(vertex_mark_prop_, v) = m;
  }
  bool vertex_marked(VertexHandle v, std::uint32_t m) const {
    return mesh_->property(vertex_mark_prop_, v) == m;
  }
  void set_edge_mark(EdgeHandle e, std::uint32_t m) { mesh_->property(edge_mark_prop_, e) = m; }
  bool edge_marked(EdgeHandle e, std::uint32_t m) const {
    return mesh_->property(edge_mark_prop_, e) == m;
  }

  // --- dirty chunks ------------------------------------------------------------------
  // Returns the chunks changed since the last drain and clears the set; each updated
  // chunk's version is bumped.
  ChunkChanges drain_dirty();
  bool has_dirty() const { return !dirty_chunks_.empty(); }

  // Fills `out` with the live faces of alive chunk `id`, vertices in first-use order. Cost
  // follows the chunk's size. Uses the scratch vertex marks.
  void chunk_geometry(ChunkId id, ChunkGeometry& out);

  // --- edits (history) ---------------------------------------------------------------
  // Opens an edit: from now until end_edit every element the gateway touches has its
  // before-image recorded (once). Edits do not nest.
  void begin_edit();
  // Closes the open edit and returns its record (bytes() tells its memory).
  std::unique_ptr<EditRecord> end_edit();
  bool in_edit() const { return edit_ != nullptr; }
  // Restore the state before / after `record`. Must be applied in stack order: undo on the
  // state right after the edit, redo on the state right after its undo.
  void undo_edit(EditRecord& record);
  void redo_edit(EditRecord& record);

  // --- whole-mesh operations (never on the per-dab path) -------------------------------
  // Removes deleted elements (OpenMesh garbage_collection), renumbering every handle.
  // Callers must drop any history first.
  void compact();
  std::size_t n_deleted_faces() const { return mesh_->n_faces() - n_live_faces_; }

  // A 64-bit hash of the live mesh in handle order: connectivity, positions, normals and
  // chunk membership. Equal fingerprints mean bit-identical meshes.
  std::uint64_t fingerprint() const;

  // A copy of the live mesh without deleted elements and engine properties (for export).
  TriMesh export_mesh() const;

 private:
  friend struct EditRecord;
  struct Journal;

  void record_vertex(VertexHandle v);
  void record_edge(EdgeHandle e);
  void record_face(FaceHandle f);
  void record_chunk(ChunkId id);
  void record_vertex_star(VertexHandle v);
  void touch_vertex(VertexHandle v);  // normals stale, chunks dirty and bounds grown
  void mark_dirty(ChunkId id);
  void add_face_to_chunk(FaceHandle f, ChunkId id);
  void split_chunk(ChunkId id);
  void merge_chunk(ChunkId id);
  void build_chunks();
  Aabb face_bounds(FaceHandle f) const;

  // note: on the heap, because OpenMesh's TriMesh has no move constructor (its "move" is a
  // deep copy that also drops the reserved headroom); moving an AdaptiveMesh moves a pointer
  std::unique_ptr<TriMesh> mesh_;
  ChunkOptions chunk_options_;
  ChunkIndex chunks_;
  OpenMesh::FPropHandleT<ChunkId> chunk_prop_;
  OpenMesh::FPropHandleT<std::uint32_t> face_mark_prop_;
  OpenMesh::VPropHandleT<std::uint32_t> vertex_mark_prop_;
  OpenMesh::EPropHandleT<std::uint32_t> edge_mark_prop_;
  OpenMesh::VPropHandleT<std::uint32_t> vertex_slot_prop_;  // scratch for chunk_geometry
  std::uint32_t mark_counter_ = 0;
  std::size_t n_live_faces_ = 0, n_live_vertices_ = 0;

  // normals to recompute: listed once per refresh (stale_prop_ == stale_mark_)
  std::vector<VertexHandle> stale_normals_;
  OpenMesh::VPropHandleT<std::uint32_t> stale_prop_;
  std::uint32_t stale_mark_ = 1;

  std::vector<ChunkId> dirty_chunks_;          // changed (or removed) since the last drain
  std::vector<ChunkId> rebalance_candidates_;  // changed since the last rebalance

  // the open edit; elements whose journal stamp equals journal_mark_ are recorded
  std::unique_ptr<Journal> edit_;
  std::uint32_t journal_mark_ = 0;
  OpenMesh::VPropHandleT<std::uint32_t> vertex_journal_prop_;
  OpenMesh::EPropHandleT<std::uint32_t> edge_journal_prop_;
  OpenMesh::FPropHandleT<std::uint32_t> face_journal_prop_;
  mutable std::vector<VertexHandle> ring_scratch_;
};

}  // namespace sculpt::engine
