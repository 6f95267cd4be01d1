#pragma once
// The chunk partition of a mesh's faces and the bounding-volume tree over the chunks.
//
// A chunk is the unit of dirtiness, of Draco encoding, of client geometry buffers and of
// undo (docs/engine.md, "Chunks and the tree"). Chunk ids are never reused within a
// session. The tree is a dynamic AABB tree over chunk bounds: inserting or removing a chunk,
// or growing its bounds, touches one root path, so its cost follows the change, not the
// mesh.

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include "engine/mesh/geometry.h"
#include "engine/mesh/trimesh.h"

namespace sculpt::engine {

using ChunkId = std::int32_t;
inline constexpr ChunkId kNoChunk = -1;

struct Chunk {
  bool alive = false;
  std::vector<FaceHandle> faces;  // members in insertion order; may hold deleted faces
  std::size_t live_faces = 0;     // members that are not deleted
  Aabb bounds;                    // conservative: contains every live member
  // bookkeeping below is not part of the undoable state
  int node = -1;                   // leaf in the tree, -1 when not alive
  std::uint64_t version = 0;       // bumped at each drain that reports the chunk
  bool dirty = false;              // listed in the dirty set
  bool rebalance_pending = false;  // listed for the next rebalance
  std::uint32_t journal_mark = 0;  // edit that recorded this chunk's before-image
};

class ChunkIndex {
 public:
  // Creates a chunk with the given members and bounds and returns its id.
  ChunkId create(std::vector<FaceHandle> faces, std::size_t live_faces, const Aabb& bounds);
  // Creates or revives chunk `id` with the given content (undo / redo restore).
  void restore(ChunkId id, bool alive, std::vector<FaceHandle> faces, std::size_t live_faces,
               const Aabb& bounds);
  void remove(ChunkId id);

  // Grows the bounds of chunk `id` to contain `box`; refits the tree path.
  void grow(ChunkId id, const Aabb& box);
  // Replaces the bounds of chunk `id` (after a recount); refits the tree path.
  void set_bounds(ChunkId id, const Aabb& box);

  Chunk& at(ChunkId id) { return chunks_[static_cast<std::size_t>(id)]; }
  const Chunk& at(ChunkId id) const { return chunks_[static_cast<std::size_t>(id)]; }
  std::size_t id_count() const { return chunks_.size(); }  // ids ever issued
  std::size_t alive_count() const { return alive_; }
  bool is_alive(ChunkId id) const {
    return id >= 0 && static_cast<std::size_t>(id) < chunks_.size() && at(id).alive;
  }

  // Calls visit(ChunkId) for every alive chunk whose bounds meet the ball.
  template <class Visit>
  void for_each_in_sphere(const Vec3& center, float radius, Visit&& visit) const;

  // Calls visit(ChunkId, t_entry) for chunks whose bounds the ray enters at or before t_max,
  // nearest entry first; visit returns the new t_max (the closest hit so far), and no box the
  // ray enters after it is visited: a pick reads the chunks in front, not all on the line.
  template <class Visit>
  void for_each_on_ray(const Vec3& origin, const Vec3& direction, float t_max, Visit&& visit) const;

  // Ids of alive chunks whose bounds meet `box` (for merge partners).
  void chunks_touching(const Aabb& box, std::vector<ChunkId>& out) const;

  // Bounds of every alive chunk (the root's box); empty when there is none.
  Aabb bounds() const { return root_ < 0 ? Aabb{} : nodes_[static_cast<std::size_t>(root_)].box; }

  // Tree depth (diagnostics).
  int depth() const;

 private:
  struct Node {
    Aabb box;
    int parent = -1;
    int left = -1, right = -1;  // both -1 for a leaf
    ChunkId chunk = kNoChunk;
  };

  int allocate_node();
  void insert_leaf(ChunkId id);
  void remove_leaf(int leaf);
  void refit_upward(int node);

  std::vector<Chunk> chunks_;
  std::vector<Node> nodes_;
  std::vector<int> free_nodes_;
  int root_ = -1;
  std::size_t alive_ = 0;
  mutable std::vector<int> stack_;  // traversal scratch
};

template <class Visit>
void ChunkIndex::for_each_in_sphere(const Vec3& center, float radius, Visit&& visit) const {
  if (root_ < 0) return;
  stack_.clear();
  stack_.push_back(root_);
  while (!stack_.empty()) {
    const Node& n = nodes_[static_cast<std::size_t>(stack_.back())];
    stack_.pop_back();
    if (!n.box.intersects_sphere(center, radius)) continue;
    if (n.left < 0) {
      visit(n.chunk);
    } else {
      stack_.push_back(n.right);
      stack_.push_back(n.left);
    }
  }
}

template <class Visit>
void ChunkIndex::for_each_on_ray(const Vec3& origin, const Vec3& direction, float t_max,
                                 Visit&& visit) const {
  if (root_ < 0) return;
  Vec3 inv_dir;
  for (int i = 0; i < 3; ++i)
    inv_dir[i] = direction[i] != 0.0f ? 1.0f / direction[i] : std::numeric_limits<float>::max();
  struct Entry {
    float t;
    int node;
  };
  const auto later = [](const Entry& a, const Entry& b) { return a.t > b.t; };
  std::vector<Entry> heap;  // note: local, not stack_: a visit may run a sphere query
  const auto push = [&](int node) {
    const float t = nodes_[static_cast<std::size_t>(node)].box.ray_entry(origin, inv_dir, t_max);
    if (t < 0.0f) return;
    heap.push_back({t, node});
    std::push_heap(heap.begin(), heap.end(), later);
  };
  push(root_);
  while (!heap.empty()) {
    std::pop_heap(heap.begin(), heap.end(), later);
    const Entry e = heap.back();
    heap.pop_back();
    if (e.t > t_max) break;  // every box left starts behind the closest hit
    const Node& n = nodes_[static_cast<std::size_t>(e.node)];
    if (n.left < 0) {
      t_max = visit(n.chunk, e.t);
    } else {
      push(n.left);
      push(n.right);
    }
  }
}

}  // namespace sculpt::engine
