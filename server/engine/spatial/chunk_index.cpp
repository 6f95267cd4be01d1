#include "engine/spatial/chunk_index.h"

#include <algorithm>
#include <cassert>

namespace sculpt::engine {

ChunkId ChunkIndex::create(std::vector<FaceHandle> faces, std::size_t live_faces,
                           const Aabb& bounds) {
  const auto id = static_cast<ChunkId>(chunks_.size());
  chunks_.emplace_back();
  restore(id, true, std::move(faces), live_faces, bounds);
  return id;
}

void ChunkIndex::restore(ChunkId id, bool alive, std::vector<FaceHandle> faces,
                         std::size_t live_faces, const Aabb& bounds) {
  if (static_cast<std::size_t>(id) >= chunks_.size())
    chunks_.resize(static_cast<std::size_t>(id) + 1);
  Chunk& c = at(id);
  if (c.alive && !alive) {
    remove(id);
    return;
  }
  c.faces = std::move(faces);
  c.live_faces = live_faces;
  c.bounds = bounds;
  if (!alive) return;
  if (!c.alive) {
    c.alive = true;
    ++alive_;
    insert_leaf(id);
  } else {
    nodes_[static_cast<std::size_t>(c.node)].box = bounds;
    refit_upward(nodes_[static_cast<std::size_t>(c.node)].parent);
  }
}

void ChunkIndex::remove(ChunkId id) {
  Chunk& c = at(id);
  if (!c.alive) return;
  remove_leaf(c.node);
  c.node = -1;
  c.alive = false;
  c.faces.clear();
  c.faces.shrink_to_fit();
  c.live_faces = 0;
  c.bounds = Aabb{};
  --alive_;
}

void ChunkIndex::grow(ChunkId id, const Aabb& box) {
  Chunk& c = at(id);
  if (c.bounds.contains(box)) return;
  c.bounds.expand(box);
  Node& leaf = nodes_[static_cast<std::size_t>(c.node)];
  leaf.box = c.bounds;
  refit_upward(leaf.parent);
}

void ChunkIndex::set_bounds(ChunkId id, const Aabb& box) {
  Chunk& c = at(id);
  c.bounds = box;
  Node& leaf = nodes_[static_cast<std::size_t>(c.node)];
  leaf.box = box;
  refit_upward(leaf.parent);
}

void ChunkIndex::chunks_touching(const Aabb& box, std::vector<ChunkId>& out) const {
  out.clear();
  if (root_ < 0) return;
  std::vector<int> stack{root_};
  auto overlaps = [&](const Aabb& a) {
    for (int i = 0; i < 3; ++i)
      if (a.min[i] > box.max[i] || a.max[i] < box.min[i]) return false;
    return !a.empty();
  };
  while (!stack.empty()) {
    const Node& n = nodes_[static_cast<std::size_t>(stack.back())];
    stack.pop_back();
    if (!overlaps(n.box)) continue;
    if (n.left < 0) {
      out.push_back(n.chunk);
    } else {
      stack.push_back(n.right);
      stack.push_back(n.left);
    }
  }
  std::sort(out.begin(), out.end());
}

int ChunkIndex::depth() const {
  int best = 0;
  for (const Node& n : nodes_) {
    if (n.left >= 0 || n.chunk == kNoChunk) continue;
    int d = 0;
    for (int p = n.parent; p >= 0; p = nodes_[static_cast<std::size_t>(p)].parent) ++d;
    best = std::max(best, d);
  }
  return best;
}

int ChunkIndex::allocate_node() {
  if (!free_nodes_.empty()) {
    const int n = free_nodes_.back();
    free_nodes_.pop_back();
    nodes_[static_cast<std::size_t>(n)] = Node{};
    return n;
  }
  nodes_.emplace_back();
  return static_cast<int>(nodes_.size()) - 1;
}

// Inserts the chunk's leaf next to the sibling that grows the tree's surface area least
// (the greedy descent of Box2D's dynamic tree, without rotations).
void ChunkIndex::insert_leaf(ChunkId id) {
  Chunk& c = at(id);
  const int leaf = allocate_node();
  nodes_[static_cast<std::size_t>(leaf)].box = c.bounds;
  nodes_[static_cast<std::size_t>(leaf)].chunk = id;
  c.node = leaf;
  if (root_ < 0) {
    root_ = leaf;
    return;
  }
  int sibling = root_;
  while (nodes_[static_cast<std::size_t>(sibling)].left >= 0) {
    const Node& n = nodes_[static_cast<std::size_t>(sibling)];
    Aabb merged = n.box;
    merged.expand(c.bounds);
    const float cost_here = merged.surface_area();
    auto descend_cost = [&](int child) {
      Aabb m = nodes_[static_cast<std::size_t>(child)].box;
      m.expand(c.bounds);
      return m.surface_area() - nodes_[static_cast<std::size_t>(child)].box.surface_area() +
             (merged.surface_area() - n.box.surface_area());
    };
    const float cost_left = descend_cost(n.left), cost_right = descend_cost(n.right);
    if (cost_here <= std::min(cost_left, cost_right)) break;
    sibling = cost_left <= cost_right ? n.left : n.right;
  }
  const int old_parent = nodes_[static_cast<std::size_t>(sibling)].parent;
  const int parent = allocate_node();
  Node& p = nodes_[static_cast<std::size_t>(parent)];
  p.parent = old_parent;
  p.left = sibling;
  p.right = leaf;
  nodes_[static_cast<std::size_t>(sibling)].parent = parent;
  nodes_[static_cast<std::size_t>(leaf)].parent = parent;
  if (old_parent < 0) {
    root_ = parent;
  } else {
    Node& op = nodes_[static_cast<std::size_t>(old_parent)];
    (op.left == sibling ? op.left : op.right) = parent;
  }
  refit_upward(parent);
}

void ChunkIndex::remove_leaf(int leaf) {
  const int parent = nodes_[static_cast<std::size_t>(leaf)].parent;
  free_nodes_.push_back(leaf);
  nodes_[static_cast<std::size_t>(leaf)].chunk = kNoChunk;
  if (parent < 0) {
    root_ = -1;
    return;
  }
  const Node p = nodes_[static_cast<std::size_t>(parent)];
  const int sibling = p.left == leaf ? p.right : p.left;
  free_nodes_.push_back(parent);
  nodes_[static_cast<std::size_t>(parent)].chunk = kNoChunk;
  nodes_[static_cast<std::size_t>(parent)].left = nodes_[static_cast<std::size_t>(parent)].right =
      -1;
  nodes_[static_cast<std::size_t>(sibling)].parent = p.parent;
  if (p.parent < 0) {
    root_ = sibling;
  } else {
    Node& gp = nodes_[static_cast<std::size_t>(p.parent)];
    (gp.left == parent ? gp.left : gp.right) = sibling;
    refit_upward(p.parent);
  }
}

void ChunkIndex::refit_upward(int node) {
  while (node >= 0) {
    Node& n = nodes_[static_cast<std::size_t>(node)];
    Aabb box = nodes_[static_cast<std::size_t>(n.left)].box;
    box.expand(nodes_[static_cast<std::size_t>(n.right)].box);
    n.box = box;
    node = n.parent;
  }
}

}  // namespace sculpt::engine
