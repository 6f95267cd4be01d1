#pragma once
// The record of one edit (a stroke): raw before/after images of the OpenMesh array entries
// it touched, plus the chunks it changed. Built by AdaptiveMesh's gateway, kept by History.

#include <cstddef>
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
};
struct EdgeImage {
  int idx;
  TriMesh::Edge item;
  unsigned status, h0_status, h1_status;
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

struct EditRecord {
  Images before;
  Images after;  // captured by the first undo
  bool has_after = false;
  std::size_t bytes() const { return before.bytes() + after.bytes(); }
  // True when the edit changed nothing (no element touched, nothing appended).
  bool is_noop() const { return before.empty(); }
};

}  // namespace sculpt::engine
