#include "engine/mesh/adaptive_mesh.h"

#include <algorithm>
#include <cassert>
#include <cstring>
#include <numeric>

#include "engine/mesh/edit_record.h"

namespace sculpt::engine {

// ---------------------------------------------------------------------------------------
// Edit records: raw before/after images of the OpenMesh arrays an edit touched.
// note: OpenMesh only appends elements (no free list) and we never garbage-collect inside
// an edit, so "truncate to the counts at begin_edit, then write the before-images back"
// restores the arrays exactly.

struct AdaptiveMesh::Journal {
  std::unique_ptr<EditRecord> record = std::make_unique<EditRecord>();
};

// ---------------------------------------------------------------------------------------

AdaptiveMesh::AdaptiveMesh(TriMesh mesh, ChunkOptions options)
    : mesh_(std::make_unique<TriMesh>(std::move(mesh))), chunk_options_(options) {
  mesh_->add_property(chunk_prop_);
  mesh_->add_property(face_mark_prop_);
  mesh_->add_property(vertex_mark_prop_);
  mesh_->add_property(edge_mark_prop_);
  mesh_->add_property(stale_prop_);
  mesh_->add_property(vertex_journal_prop_);
  mesh_->add_property(edge_journal_prop_);
  mesh_->add_property(face_journal_prop_);
  mesh_->add_property(vertex_slot_prop_);
  // note: headroom, so the first dabs do not copy every array of a big mesh when OpenMesh
  // grows them from exactly full (a 60 ms first dab at 1.3M faces)
  mesh_->reserve(mesh_->n_vertices() + mesh_->n_vertices() / 4 + 4096,
                 mesh_->n_edges() + mesh_->n_edges() / 4 + 12288,
                 mesh_->n_faces() + mesh_->n_faces() / 4 + 8192);
  for (auto f : mesh_->faces()) {
    mesh_->property(chunk_prop_, f) = kNoChunk;
    mesh_->property(face_mark_prop_, f) = 0;
    mesh_->property(face_journal_prop_, f) = 0;
  }
  for (auto v : mesh_->vertices()) {
    mesh_->property(vertex_mark_prop_, v) = 0;
    mesh_->property(stale_prop_, v) = 0;
    mesh_->property(vertex_journal_prop_, v) = 0;
    mesh_->set_normal(v, compute_vertex_normal(v));
  }
  for (auto e : mesh_->edges()) {
    mesh_->property(edge_mark_prop_, e) = 0;
    mesh_->property(edge_journal_prop_, e) = 0;
  }
  n_live_faces_ = 0;
  for (auto f : mesh_->faces()) (void)f, ++n_live_faces_;
  n_live_vertices_ = 0;
  for (auto v : mesh_->vertices()) (void)v, ++n_live_vertices_;
  build_chunks();
}

AdaptiveMesh::AdaptiveMesh(AdaptiveMesh&&) noexcept = default;
AdaptiveMesh& AdaptiveMesh::operator=(AdaptiveMesh&&) noexcept = default;
AdaptiveMesh::~AdaptiveMesh() = default;

// Initial partition: recursive median split of face centroids along the longest axis until
// each chunk holds at most half of max_faces_per_chunk, so refinement has room before the
// first split.
void AdaptiveMesh::build_chunks() {
  struct Item {
    FaceHandle f;
    Vec3 c;
  };
  std::vector<Item> items;
  items.reserve(n_live_faces_);
  for (auto f : mesh_->faces()) {
    auto h = mesh_->halfedge_handle(f);
    const Vec3 a = mesh_->point(mesh_->to_vertex_handle(h));
    h = mesh_->next_halfedge_handle(h);
    const Vec3 b = mesh_->point(mesh_->to_vertex_handle(h));
    const Vec3 c = mesh_->point(mesh_->from_vertex_handle(mesh_->halfedge_handle(f)));
    items.push_back({f, (a + b + c) / 3.0f});
  }
  const std::size_t leaf = std::max<std::size_t>(1, chunk_options_.max_faces_per_chunk / 2);
  struct Range {
    std::size_t begin, end;
  };
  std::vector<Range> todo{{0, items.size()}};
  std::vector<Range> leaves;
  while (!todo.empty()) {
    const Range r = todo.back();
    todo.pop_back();
    if (r.end - r.begin <= leaf) {
      if (r.end > r.begin) leaves.push_back(r);
      continue;
    }
    Aabb box;
    for (std::size_t i = r.begin; i < r.end; ++i) box.expand(items[i].c);
    const Vec3 e = box.extent();
    const int axis = e[0] >= e[1] && e[0] >= e[2] ? 0 : (e[1] >= e[2] ? 1 : 2);
    const std::size_t mid = r.begin + (r.end - r.begin) / 2;
    std::nth_element(
        items.begin() + static_cast<std::ptrdiff_t>(r.begin),
        items.begin() + static_cast<std::ptrdiff_t>(mid),
        items.begin() + static_cast<std::ptrdiff_t>(r.end), [axis](const Item& x, const Item& y) {
          return x.c[axis] < y.c[axis] || (x.c[axis] == y.c[axis] && x.f.idx() < y.f.idx());
        });
    todo.push_back({mid, r.end});
    todo.push_back({r.begin, mid});
  }
  for (const Range& r : leaves) {
    std::vector<FaceHandle> faces;
    faces.reserve(r.end - r.begin);
    Aabb bounds;
    for (std::size_t i = r.begin; i < r.end; ++i) {
      faces.push_back(items[i].f);
      bounds.expand(face_bounds(items[i].f));
    }
    std::sort(faces.begin(), faces.end());
    const ChunkId id = chunks_.create(faces, faces.size(), bounds);
    for (FaceHandle f : faces) mesh_->property(chunk_prop_, f) = id;
  }
}

Aabb AdaptiveMesh::face_bounds(FaceHandle f) const {
  Aabb box;
  for (auto v : face_vertices(*mesh_, f)) box.expand(mesh_->point(v));
  return box;
}

// ---------------------------------------------------------------------------------------
// journal

void AdaptiveMesh::record_vertex(VertexHandle v) {
  if (!edit_ || static_cast<std::size_t>(v.idx()) >= edit_->record->before.n_vertices) return;
  auto& stamp = mesh_->property(vertex_journal_prop_, v);
  if (stamp == journal_mark_) return;
  stamp = journal_mark_;
  edit_->record->before.vertices.push_back(
      {v.idx(), mesh_->vertex(v), mesh_->point(v), mesh_->normal(v), mesh_->status(v).bits()});
}

void AdaptiveMesh::record_edge(EdgeHandle e) {
  if (!edit_ || static_cast<std::size_t>(e.idx()) >= edit_->record->before.n_edges) return;
  auto& stamp = mesh_->property(edge_journal_prop_, e);
  if (stamp == journal_mark_) return;
  stamp = journal_mark_;
  edit_->record->before.edges.push_back({e.idx(), mesh_->edge(e), mesh_->status(e).bits(),
                                         mesh_->status(mesh_->halfedge_handle(e, 0)).bits(),
                                         mesh_->status(mesh_->halfedge_handle(e, 1)).bits()});
}

void AdaptiveMesh::record_face(FaceHandle f) {
  if (!edit_ || static_cast<std::size_t>(f.idx()) >= edit_->record->before.n_faces) return;
  auto& stamp = mesh_->property(face_journal_prop_, f);
  if (stamp == journal_mark_) return;
  stamp = journal_mark_;
  edit_->record->before.faces.push_back(
      {f.idx(), mesh_->face(f), mesh_->status(f).bits(), mesh_->property(chunk_prop_, f)});
}

void AdaptiveMesh::record_chunk(ChunkId id) {
  if (!edit_) return;
  Chunk& c = chunks_.at(id);
  if (c.journal_mark == journal_mark_) return;
  c.journal_mark = journal_mark_;
  edit_->record->before.chunks.push_back({id, c.alive, c.faces, c.live_faces, c.bounds});
}

// The vertex, its 1-ring, its faces and every edge of those faces: all that a collapse
// involving `v` may rewrite.
void AdaptiveMesh::record_vertex_star(VertexHandle v) {
  if (!edit_) return;
  record_vertex(v);
  for (auto h : outgoing(*mesh_, v)) {
    record_vertex(mesh_->to_vertex_handle(h));
    record_edge(mesh_->edge_handle(h));
    const FaceHandle f = mesh_->face_handle(h);
    if (!f.is_valid()) continue;
    record_face(f);
    for (auto fh : face_halfedges(*mesh_, f)) record_edge(mesh_->edge_handle(fh));
  }
}

void AdaptiveMesh::begin_edit() {
  assert(!edit_ && "edits do not nest");
  edit_ = std::make_unique<Journal>();
  ++journal_mark_;
  Images& b = edit_->record->before;
  b.n_vertices = mesh_->n_vertices();
  b.n_edges = mesh_->n_edges();
  b.n_faces = mesh_->n_faces();
  b.n_live_faces = n_live_faces_;
  b.n_live_vertices = n_live_vertices_;
}

std::unique_ptr<EditRecord> AdaptiveMesh::end_edit() {
  assert(edit_);
  auto record = std::move(edit_->record);
  edit_.reset();
  auto shrink = [](auto& v) { v.shrink_to_fit(); };
  shrink(record->before.vertices);
  shrink(record->before.edges);
  shrink(record->before.faces);
  shrink(record->before.chunks);
  return record;
}

void AdaptiveMesh::undo_edit(EditRecord& record) {
  assert(!edit_);
  Images& before = record.before;
  Images& after = record.after;
  if (!record.has_after) {
    // capture the state the edit left, for redo: the same elements, plus everything it appended
    after = Images{};
    after.n_vertices = mesh_->n_vertices();
    after.n_edges = mesh_->n_edges();
    after.n_faces = mesh_->n_faces();
    after.n_live_faces = n_live_faces_;
    after.n_live_vertices = n_live_vertices_;
    auto vimg = [&](int i) {
      const VertexHandle v(i);
      return VertexImage{i, mesh_->vertex(v), mesh_->point(v), mesh_->normal(v),
                         mesh_->status(v).bits()};
    };
    auto eimg = [&](int i) {
      const EdgeHandle e(i);
      return EdgeImage{i, mesh_->edge(e), mesh_->status(e).bits(),
                       mesh_->status(mesh_->halfedge_handle(e, 0)).bits(),
                       mesh_->status(mesh_->halfedge_handle(e, 1)).bits()};
    };
    auto fimg = [&](int i) {
      const FaceHandle f(i);
      return FaceImage{i, mesh_->face(f), mesh_->status(f).bits(), mesh_->property(chunk_prop_, f)};
    };
    for (const auto& im : before.vertices) after.vertices.push_back(vimg(im.idx));
    for (auto i = before.n_vertices; i < after.n_vertices; ++i)
      after.vertices.push_back(vimg(static_cast<int>(i)));
    for (const auto& im : before.edges) after.edges.push_back(eimg(im.idx));
    for (auto i = before.n_edges; i < after.n_edges; ++i)
      after.edges.push_back(eimg(static_cast<int>(i)));
    for (const auto& im : before.faces) after.faces.push_back(fimg(im.idx));
    for (auto i = before.n_faces; i < after.n_faces; ++i)
      after.faces.push_back(fimg(static_cast<int>(i)));
    for (const auto& im : before.chunks) {
      const Chunk& c = chunks_.at(im.id);
      after.chunks.push_back({im.id, c.alive, c.faces, c.live_faces, c.bounds});
    }
    record.has_after = true;
  }
  mesh_->resize(before.n_vertices, before.n_edges, before.n_faces);
  for (const auto& im : before.vertices) im.write_to(*mesh_);
  for (const auto& im : before.edges) im.write_to(*mesh_);
  for (const auto& im : before.faces) {
    const FaceHandle f(im.idx);
    mesh_->face(f) = im.item;
    mesh_->status(f).set_bits(im.status);
    mesh_->property(chunk_prop_, f) = im.chunk;
  }
  for (const auto& im : before.chunks) {
    chunks_.restore(im.id, im.alive, im.faces, im.live_faces, im.bounds);
    mark_dirty(im.id);
  }
  n_live_faces_ = before.n_live_faces;
  n_live_vertices_ = before.n_live_vertices;
  stale_normals_.clear();
  ++stale_mark_;
}

void AdaptiveMesh::redo_edit(EditRecord& record) {
  assert(!edit_ && record.has_after);
  const Images& after = record.after;
  mesh_->resize(after.n_vertices, after.n_edges, after.n_faces);
  // note: appended elements get fresh scratch properties; zero them so stamps stay valid
  for (auto i = record.before.n_vertices; i < after.n_vertices; ++i) {
    const VertexHandle v(static_cast<int>(i));
    mesh_->property(vertex_mark_prop_, v) = 0;
    mesh_->property(stale_prop_, v) = 0;
    mesh_->property(vertex_journal_prop_, v) = 0;
  }
  for (auto i = record.before.n_edges; i < after.n_edges; ++i) {
    const EdgeHandle e(static_cast<int>(i));
    mesh_->property(edge_mark_prop_, e) = 0;
    mesh_->property(edge_journal_prop_, e) = 0;
  }
  for (auto i = record.before.n_faces; i < after.n_faces; ++i) {
    const FaceHandle f(static_cast<int>(i));
    mesh_->property(face_mark_prop_, f) = 0;
    mesh_->property(face_journal_prop_, f) = 0;
  }
  for (const auto& im : after.vertices) im.write_to(*mesh_);
  for (const auto& im : after.edges) im.write_to(*mesh_);
  for (const auto& im : after.faces) {
    const FaceHandle f(im.idx);
    mesh_->face(f) = im.item;
    mesh_->status(f).set_bits(im.status);
    mesh_->property(chunk_prop_, f) = im.chunk;
  }
  for (const auto& im : after.chunks) {
    chunks_.restore(im.id, im.alive, im.faces, im.live_faces, im.bounds);
    mark_dirty(im.id);
  }
  n_live_faces_ = after.n_live_faces;
  n_live_vertices_ = after.n_live_vertices;
  stale_normals_.clear();
  ++stale_mark_;
}

// ---------------------------------------------------------------------------------------
// bookkeeping shared by the gateway operations

void AdaptiveMesh::mark_dirty(ChunkId id) {
  Chunk& c = chunks_.at(id);
  if (!c.dirty) {
    c.dirty = true;
    dirty_chunks_.push_back(id);
  }
  if (!c.rebalance_pending) {
    c.rebalance_pending = true;
    rebalance_candidates_.push_back(id);
  }
}

// `v` moved or its fan changed: its normal and its neighbours' normals are stale, and the
// chunks of its faces are dirty and must contain it.
void AdaptiveMesh::touch_vertex(VertexHandle v) {
  auto stale = [this](VertexHandle u) {
    auto& s = mesh_->property(stale_prop_, u);
    if (s == stale_mark_) return;
    s = stale_mark_;
    stale_normals_.push_back(u);
  };
  stale(v);
  Aabb point_box;
  point_box.expand(mesh_->point(v));
  ChunkId done = kNoChunk;  // note: a vertex's faces are nearly always in one chunk
  for (auto h : outgoing(*mesh_, v)) {
    stale(mesh_->to_vertex_handle(h));
    const FaceHandle f = mesh_->face_handle(h);
    if (!f.is_valid()) continue;
    const ChunkId id = mesh_->property(chunk_prop_, f);
    if (id == done) continue;
    done = id;
    Chunk& c = chunks_.at(id);
    if (!c.bounds.contains(point_box)) {
      record_chunk(id);
      chunks_.grow(id, point_box);
    }
    mark_dirty(id);
  }
}

void AdaptiveMesh::add_face_to_chunk(FaceHandle f, ChunkId id) {
  record_chunk(id);
  mesh_->property(chunk_prop_, f) = id;
  Chunk& c = chunks_.at(id);
  c.faces.push_back(f);
  ++c.live_faces;
  chunks_.grow(id, face_bounds(f));
  mark_dirty(id);
}

// ---------------------------------------------------------------------------------------
// the gateway

SplitResult AdaptiveMesh::split_edge(EdgeHandle e, const Vec3& p) {
  assert(!mesh_->status(e).deleted());
  const HalfedgeHandle h0 = mesh_->halfedge_handle(e, 0), o0 = mesh_->halfedge_handle(e, 1);
  const FaceHandle f0 = mesh_->face_handle(h0), f3 = mesh_->face_handle(o0);
  const VertexHandle v1 =
      f0.is_valid() ? mesh_->to_vertex_handle(mesh_->next_halfedge_handle(h0)) : VertexHandle();
  const VertexHandle v3 =
      f3.is_valid() ? mesh_->to_vertex_handle(mesh_->next_halfedge_handle(o0)) : VertexHandle();
  if (edit_) {
    record_edge(e);
    for (HalfedgeHandle h : {h0, o0}) {
      record_vertex(mesh_->to_vertex_handle(h));
      record_edge(mesh_->edge_handle(mesh_->next_halfedge_handle(h)));
      record_edge(mesh_->edge_handle(mesh_->prev_halfedge_handle(h)));
      if (mesh_->face_handle(h).is_valid()) record_face(mesh_->face_handle(h));
    }
    if (v1.is_valid()) record_vertex(v1);
    if (v3.is_valid()) record_vertex(v3);
  }

  const auto first_new_face = static_cast<int>(mesh_->n_faces());
  const VertexHandle vh = mesh_->add_vertex(p);
  mesh_->set_normal(vh, Vec3(0.0f));
  mesh_->property(vertex_mark_prop_, vh) = 0;
  mesh_->property(stale_prop_, vh) = 0;
  mesh_->property(vertex_journal_prop_, vh) = 0;
  const auto first_new_edge = static_cast<int>(mesh_->n_edges());
  mesh_->split(e, vh);
  for (auto i = first_new_edge; i < static_cast<int>(mesh_->n_edges()); ++i) {
    mesh_->property(edge_mark_prop_, EdgeHandle(i)) = 0;
    mesh_->property(edge_journal_prop_, EdgeHandle(i)) = 0;
  }

  SplitResult result;
  result.vertex = vh;
  // note: TriConnectivity::split appends the child of f0 first, then the child of f3
  int next_face = first_new_face;
  int slot = 0;
  for (const auto& [parent, opposite] : {std::pair{f0, v1}, std::pair{f3, v3}}) {
    if (!parent.is_valid()) continue;
    const FaceHandle child(next_face++);
    mesh_->property(face_mark_prop_, child) = mesh_->property(face_mark_prop_, parent);
    mesh_->property(face_journal_prop_, child) = 0;
    add_face_to_chunk(child, mesh_->property(chunk_prop_, parent));
    ++n_live_faces_;
    result.parent_faces[slot] = parent;
    result.new_faces[slot] = child;
    result.connection_edges[slot] = mesh_->edge_handle(mesh_->find_halfedge(vh, opposite));
    ++slot;
  }
  ++n_live_vertices_;
  touch_vertex(vh);
  return result;
}

bool AdaptiveMesh::is_collapse_ok(HalfedgeHandle h) const {
  const EdgeHandle e = mesh_->edge_handle(h);
  if (mesh_->status(e).deleted() || mesh_->is_boundary(e)) return false;
  const VertexHandle v0 = mesh_->from_vertex_handle(h), v1 = mesh_->to_vertex_handle(h);
  if (mesh_->is_boundary(v0) || mesh_->is_boundary(v1)) return false;
  const VertexHandle vl = mesh_->to_vertex_handle(mesh_->next_halfedge_handle(h));
  const VertexHandle vr =
      mesh_->to_vertex_handle(mesh_->next_halfedge_handle(mesh_->opposite_halfedge_handle(h)));
  if (vl == vr) return false;
  // the link condition: v0 and v1 share exactly the neighbours vl and vr
  ring_scratch_.clear();
  for (auto v : neighbours(*mesh_, v0)) ring_scratch_.push_back(v);
  for (auto v : neighbours(*mesh_, v1)) {
    if (v == vl || v == vr) continue;
    if (std::find(ring_scratch_.begin(), ring_scratch_.end(), v) != ring_scratch_.end())
      return false;
  }
  // no vertex may drop below valence 3 (that would leave a doubled face)
  if (valence(*mesh_, vl) <= 3 || valence(*mesh_, vr) <= 3) return false;
  if (valence(*mesh_, v0) + valence(*mesh_, v1) < 7) return false;
  return true;
}

bool AdaptiveMesh::collapse_edge(HalfedgeHandle h, const Vec3& p) {
  if (!is_collapse_ok(h)) return false;
  const VertexHandle v0 = mesh_->from_vertex_handle(h), v1 = mesh_->to_vertex_handle(h);
  const FaceHandle fl = mesh_->face_handle(h);
  const FaceHandle fr = mesh_->face_handle(mesh_->opposite_halfedge_handle(h));
  record_vertex_star(v0);
  record_vertex_star(v1);
  for (FaceHandle f : {fl, fr}) {
    const ChunkId id = mesh_->property(chunk_prop_, f);
    record_chunk(id);
    --chunks_.at(id).live_faces;
    mark_dirty(id);
  }
  mesh_->collapse(h);
  n_live_faces_ -= 2;
  --n_live_vertices_;
  mesh_->set_point(v1, p);
  touch_vertex(v1);
  return true;
}

bool AdaptiveMesh::flip_edge(EdgeHandle e) {
  if (mesh_->is_boundary(e) || !mesh_->is_flip_ok(e)) return false;
  const HalfedgeHandle h0 = mesh_->halfedge_handle(e, 0), h1 = mesh_->halfedge_handle(e, 1);
  const FaceHandle fa = mesh_->face_handle(h0), fb = mesh_->face_handle(h1);
  VertexHandle corners[4] = {mesh_->to_vertex_handle(h0), mesh_->to_vertex_handle(h1),
                             mesh_->to_vertex_handle(mesh_->next_halfedge_handle(h0)),
                             mesh_->to_vertex_handle(mesh_->next_halfedge_handle(h1))};
  if (edit_) {
    for (FaceHandle f : {fa, fb}) {
      record_face(f);
      for (auto fh : face_halfedges(*mesh_, f)) record_edge(mesh_->edge_handle(fh));
    }
    for (VertexHandle v : corners) record_vertex(v);
  }
  mesh_->flip(e);
  for (FaceHandle f : {fa, fb}) {
    const ChunkId id = mesh_->property(chunk_prop_, f);
    const Aabb box = face_bounds(f);
    if (!chunks_.at(id).bounds.contains(box)) {
      record_chunk(id);
      chunks_.grow(id, box);
    }
    mark_dirty(id);
  }
  for (VertexHandle v : corners) touch_vertex(v);
  return true;
}

void AdaptiveMesh::move_vertex(VertexHandle v, const Vec3& p) {
  record_vertex(v);
  mesh_->set_point(v, p);
  touch_vertex(v);
}

bool AdaptiveMesh::move_keeps_surface(VertexHandle v, const Vec3& p) const {
  constexpr float kMinHeightRatio = 1e-4f;  // |cross| >= ratio * longest^2
  constexpr float kFoldDot = -0.5f;         // cosine of 120 degrees
  Vec3 first(0.0f), previous(0.0f);
  bool has_previous = false;
  for (auto h : outgoing(*mesh_, v)) {
    if (!mesh_->face_handle(h).is_valid()) {
      has_previous = false;
      continue;
    }
    const HalfedgeHandle link = mesh_->next_halfedge_handle(h);
    const Vec3 a = mesh_->point(mesh_->to_vertex_handle(h));
    const Vec3 b = mesh_->point(mesh_->to_vertex_handle(link));
    const Vec3 n = OpenMesh::cross(a - p, b - p);
    const float longest2 = std::max({(a - p).sqrnorm(), (b - p).sqrnorm(), (b - a).sqrnorm()});
    const float len = n.norm();
    if (len <= kMinHeightRatio * longest2) return false;
    // against the face across the link edge, which does not contain v
    const FaceHandle g = mesh_->opposite_face_handle(link);
    if (g.is_valid()) {
      const HalfedgeHandle gh = mesh_->opposite_halfedge_handle(link);
      const Vec3 c = mesh_->point(mesh_->to_vertex_handle(mesh_->next_halfedge_handle(gh)));
      const Vec3 ng = area_vector(b, a, c);
      if (OpenMesh::dot(n, ng) < kFoldDot * len * ng.norm()) return false;
    }
    // against the previous face around v
    if (has_previous && OpenMesh::dot(n, previous) < kFoldDot * len * previous.norm()) return false;
    if (first == Vec3(0.0f)) first = n;
    previous = n;
    has_previous = true;
  }
  if (has_previous && first != previous &&
      OpenMesh::dot(first, previous) < kFoldDot * first.norm() * previous.norm())
    return false;
  return true;
}

bool AdaptiveMesh::flip_keeps_surface(EdgeHandle e) const {
  constexpr float kMinHeightRatio = 1e-4f;
  constexpr float kFoldDot = -0.5f;
  const HalfedgeHandle h = mesh_->halfedge_handle(e, 0), o = mesh_->halfedge_handle(e, 1);
  const Vec3 a = mesh_->point(mesh_->to_vertex_handle(h)),
             b = mesh_->point(mesh_->to_vertex_handle(o));
  const HalfedgeHandle a1 = mesh_->next_halfedge_handle(h), a2 = mesh_->next_halfedge_handle(a1);
  const HalfedgeHandle b1 = mesh_->next_halfedge_handle(o), b2 = mesh_->next_halfedge_handle(b1);
  const Vec3 c = mesh_->point(mesh_->to_vertex_handle(a1)),
             d = mesh_->point(mesh_->to_vertex_handle(b1));
  // the flip makes (c, d, a) from edges d->a, a->c and (d, c, b) from c->b, b->d
  const Vec3 n1 = area_vector(c, d, a), n2 = area_vector(d, c, b);
  const float l1 = n1.norm(), l2 = n2.norm(), cd2 = (d - c).sqrnorm();
  if (l1 <= kMinHeightRatio * std::max({cd2, (a - c).sqrnorm(), (a - d).sqrnorm()})) return false;
  if (l2 <= kMinHeightRatio * std::max({cd2, (b - c).sqrnorm(), (b - d).sqrnorm()})) return false;
  if (OpenMesh::dot(n1, n2) < kFoldDot * l1 * l2) return false;
  auto folds = [&](HalfedgeHandle outer, const Vec3& n, float l) {
    const HalfedgeHandle gh = mesh_->opposite_halfedge_handle(outer);
    if (!mesh_->face_handle(gh).is_valid()) return false;
    const Vec3 ng = area_vector(
        mesh_->point(mesh_->from_vertex_handle(gh)), mesh_->point(mesh_->to_vertex_handle(gh)),
        mesh_->point(mesh_->to_vertex_handle(mesh_->next_halfedge_handle(gh))));
    return OpenMesh::dot(n, ng) < kFoldDot * l * ng.norm();
  };
  return !(folds(a1, n1, l1) || folds(b2, n1, l1) || folds(a2, n2, l2) || folds(b1, n2, l2));
}

bool AdaptiveMesh::move_vertex_guarded(VertexHandle v, const Vec3& p) {
  const Vec3 from = mesh_->point(v);
  Vec3 step = p - from;
  for (int attempt = 0; attempt < 3; ++attempt, step *= 0.5f) {
    const Vec3 target = from + step;
    if (move_keeps_surface(v, target)) {
      move_vertex(v, target);
      return true;
    }
  }
  return false;
}

Vec3 AdaptiveMesh::compute_vertex_normal(VertexHandle v) const {
  const Vec3 p = mesh_->point(v);
  Vec3 n(0.0f);
  for (auto h : outgoing(*mesh_, v)) {
    if (!mesh_->face_handle(h).is_valid()) continue;
    const Vec3 a = mesh_->point(mesh_->to_vertex_handle(h));
    const Vec3 b = mesh_->point(mesh_->to_vertex_handle(mesh_->next_halfedge_handle(h)));
    n += OpenMesh::cross(a - p, b - p);
  }
  const float len = n.norm();
  return len > 0.0f ? n / len : Vec3(0.0f);
}

void AdaptiveMesh::refresh_normals() {
  for (VertexHandle v : stale_normals_) {
    if (mesh_->status(v).deleted()) continue;
    const Vec3 n = compute_vertex_normal(v);
    if (n == mesh_->normal(v)) continue;
    record_vertex(v);
    mesh_->set_normal(v, n);
    for (auto f : faces_around(*mesh_, v)) mark_dirty(mesh_->property(chunk_prop_, f));
  }
  stale_normals_.clear();
  ++stale_mark_;
}

// ---------------------------------------------------------------------------------------
// chunk maintenance

void AdaptiveMesh::rebalance_chunks() {
  // note: candidates in ascending id order, never in insertion or address order
  std::sort(rebalance_candidates_.begin(), rebalance_candidates_.end());
  const std::vector<ChunkId> candidates = std::move(rebalance_candidates_);
  rebalance_candidates_.clear();
  for (ChunkId id : candidates) chunks_.at(id).rebalance_pending = false;
  for (ChunkId id : candidates) {
    if (!chunks_.is_alive(id)) continue;
    const Chunk& c = chunks_.at(id);
    if (c.live_faces > chunk_options_.max_faces_per_chunk) {
      split_chunk(id);
    } else if (c.live_faces < chunk_options_.min_faces_per_chunk && chunks_.alive_count() > 1) {
      merge_chunk(id);
    } else if (c.faces.size() > 2 * c.live_faces + 64) {
      // drop deleted members so queries do not walk them
      record_chunk(id);
      Chunk& m = chunks_.at(id);
      std::erase_if(m.faces, [this](FaceHandle f) { return mesh_->status(f).deleted(); });
    }
  }
}

void AdaptiveMesh::split_chunk(ChunkId id) {
  record_chunk(id);
  struct Item {
    FaceHandle f;
    Vec3 c;
  };
  std::vector<Item> items;
  Aabb centroids;
  for (FaceHandle f : chunks_.at(id).faces) {
    if (mesh_->status(f).deleted()) continue;
    Vec3 c(0.0f);
    for (auto v : face_vertices(*mesh_, f)) c += mesh_->point(v);
    c /= 3.0f;
    centroids.expand(c);
    items.push_back({f, c});
  }
  const Vec3 e = centroids.extent();
  const int axis = e[0] >= e[1] && e[0] >= e[2] ? 0 : (e[1] >= e[2] ? 1 : 2);
  const auto mid = static_cast<std::ptrdiff_t>(items.size() / 2);
  std::nth_element(items.begin(), items.begin() + mid, items.end(),
                   [axis](const Item& a, const Item& b) {
                     return a.c[axis] < b.c[axis] || (a.c[axis] == b.c[axis] && a.f < b.f);
                   });
  std::vector<FaceHandle> keep, move;
  Aabb keep_box, move_box;
  for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(items.size()); ++i) {
    const FaceHandle f = items[static_cast<std::size_t>(i)].f;
    (i < mid ? keep : move).push_back(f);
    (i < mid ? keep_box : move_box).expand(face_bounds(f));
  }
  std::sort(keep.begin(), keep.end());
  std::sort(move.begin(), move.end());
  const std::size_t keep_count = keep.size();
  chunks_.restore(id, true, std::move(keep), keep_count, keep_box);
  const std::size_t move_count = move.size();
  const ChunkId fresh = chunks_.create(move, move_count, move_box);
  if (edit_) {
    chunks_.at(fresh).journal_mark = journal_mark_;
    edit_->record->before.chunks.push_back({fresh, false, {}, 0, Aabb{}});
  }
  for (FaceHandle f : move) {
    record_face(f);
    mesh_->property(chunk_prop_, f) = fresh;
  }
  mark_dirty(id);
  mark_dirty(fresh);
}

// Moves the chunk's faces into the smallest chunk whose bounds touch it, then removes it.
void AdaptiveMesh::merge_chunk(ChunkId id) {
  std::vector<ChunkId> near;
  chunks_.chunks_touching(chunks_.at(id).bounds, near);
  ChunkId target = kNoChunk;
  for (ChunkId other : near) {
    if (other == id) continue;
    if (target == kNoChunk || chunks_.at(other).live_faces < chunks_.at(target).live_faces)
      target = other;
  }
  if (target == kNoChunk) return;
  record_chunk(id);
  record_chunk(target);
  Chunk& dst = chunks_.at(target);
  Aabb box = dst.bounds;
  for (FaceHandle f : chunks_.at(id).faces) {
    if (mesh_->status(f).deleted()) continue;
    record_face(f);
    mesh_->property(chunk_prop_, f) = target;
    dst.faces.push_back(f);
    ++dst.live_faces;
    box.expand(face_bounds(f));
  }
  chunks_.set_bounds(target, box);
  chunks_.remove(id);
  mark_dirty(id);
  mark_dirty(target);
}

// ---------------------------------------------------------------------------------------
// queries

void AdaptiveMesh::faces_in_sphere(const Vec3& center, float radius,
                                   std::vector<FaceHandle>& out) const {
  const std::size_t first = out.size();
  chunks_.for_each_in_sphere(center, radius, [&](ChunkId id) {
    for (FaceHandle f : chunks_.at(id).faces) {
      if (mesh_->status(f).deleted()) continue;
      const auto [a, b, c] = face_points(*mesh_, f).p;
      // cheap reject first: the triangle's box against the ball's box
      bool apart = false;
      for (int i = 0; i < 3 && !apart; ++i)
        apart = std::min({a[i], b[i], c[i]}) > center[i] + radius ||
                std::max({a[i], b[i], c[i]}) < center[i] - radius;
      if (!apart && triangle_intersects_sphere(a, b, c, center, radius)) out.push_back(f);
    }
  });
  std::sort(out.begin() + static_cast<std::ptrdiff_t>(first), out.end());
}

std::optional<RayHit> AdaptiveMesh::pick(const Vec3& origin, const Vec3& direction) const {
  std::optional<RayHit> best;
  chunks_.for_each_on_ray(origin, direction, std::numeric_limits<float>::max(),
                          [&](ChunkId id, float) {
                            for (FaceHandle f : chunks_.at(id).faces) {
                              if (mesh_->status(f).deleted()) continue;
                              const auto [a, b, c] = face_points(*mesh_, f).p;
                              const float t = ray_triangle(origin, direction, a, b, c);
                              if (t < 0.0f) continue;
                              // note: ties broken by face index so the pick does not depend on
                              // traversal order
                              if (!best || t < best->t || (t == best->t && f < best->face)) {
                                Vec3 n = area_vector(a, b, c);
                                const float len = n.norm();
                                n = len > 0.0f ? n / len : Vec3(0.0f);
                                if (OpenMesh::dot(n, direction) > 0.0f) n = -n;
                                best = RayHit{f, t, origin + direction * t, n};
                              }
                            }
                            return best ? best->t : std::numeric_limits<float>::max();
                          });
  return best;
}

// ---------------------------------------------------------------------------------------

void AdaptiveMesh::chunk_geometry(ChunkId id, ChunkGeometry& out) {
  const Chunk& c = chunks_.at(id);
  out.id = id;
  out.version = c.version;
  out.positions.clear();
  out.normals.clear();
  out.vertex_ids.clear();
  out.indices.clear();
  const std::uint32_t listed = new_mark();
  for (FaceHandle f : c.faces) {
    if (mesh_->status(f).deleted()) continue;
    for (VertexHandle v : face_vertices(*mesh_, f)) {
      if (!vertex_marked(v, listed)) {
        set_vertex_mark(v, listed);
        mesh_->property(vertex_slot_prop_, v) = static_cast<std::uint32_t>(out.vertex_ids.size());
        out.vertex_ids.push_back(static_cast<std::uint32_t>(v.idx()));
        const Vec3 p = mesh_->point(v), n = mesh_->normal(v);
        out.positions.insert(out.positions.end(), {p[0], p[1], p[2]});
        out.normals.insert(out.normals.end(), {n[0], n[1], n[2]});
      }
      out.indices.push_back(mesh_->property(vertex_slot_prop_, v));
    }
  }
}

ChunkChanges AdaptiveMesh::drain_dirty() {
  ChunkChanges changes;
  std::sort(dirty_chunks_.begin(), dirty_chunks_.end());
  for (ChunkId id : dirty_chunks_) {
    Chunk& c = chunks_.at(id);
    c.dirty = false;
    if (c.alive) {
      ++c.version;
      changes.updated.push_back(id);
    } else {
      changes.removed.push_back(id);
    }
  }
  dirty_chunks_.clear();
  return changes;
}

void AdaptiveMesh::compact() {
  assert(!edit_);
  mesh_->garbage_collection();
  for (ChunkId id = 0; id < static_cast<ChunkId>(chunks_.id_count()); ++id) {
    if (chunks_.is_alive(id)) chunks_.at(id).faces.clear();
  }
  for (auto f : mesh_->faces()) chunks_.at(mesh_->property(chunk_prop_, f)).faces.push_back(f);
  for (ChunkId id = 0; id < static_cast<ChunkId>(chunks_.id_count()); ++id) {
    if (chunks_.is_alive(id)) chunks_.at(id).live_faces = chunks_.at(id).faces.size();
  }
  stale_normals_.clear();
  ++stale_mark_;
}

namespace {

struct Hasher {
  // note: FNV-1a 64 with the offset basis missing its last digit (14695981039346656037 is
  // the standard one); every stored fingerprint depends on this value, so it stays
  std::uint64_t h = 1469598103934665603ull;
  void bytes(const void* p, std::size_t n) {
    const auto* b = static_cast<const unsigned char*>(p);
    for (std::size_t i = 0; i < n; ++i) {
      h ^= b[i];
      h *= 1099511628211ull;
    }
  }
  template <class T>
  void value(const T& v) {
    bytes(&v, sizeof(v));
  }
};

}  // namespace

std::uint64_t AdaptiveMesh::fingerprint() const {
  Hasher hs;
  hs.value(n_live_vertices_);
  hs.value(n_live_faces_);
  for (auto v : mesh_->vertices()) {
    hs.value(v.idx());
    const Vec3 p = mesh_->point(v), n = mesh_->normal(v);
    hs.bytes(p.data(), sizeof(float) * 3);
    hs.bytes(n.data(), sizeof(float) * 3);
  }
  for (auto f : mesh_->faces()) {
    hs.value(f.idx());
    for (auto v : mesh_->fv_range(f)) hs.value(v.idx());
    hs.value(mesh_->property(chunk_prop_, f));
  }
  return hs.h;
}

TriMesh AdaptiveMesh::export_mesh() const {
  TriMesh out;
  out.reserve(n_live_vertices_, n_live_faces_ * 3 / 2, n_live_faces_);
  std::vector<int> remap(mesh_->n_vertices(), -1);
  for (auto v : mesh_->vertices()) {
    const VertexHandle nv = out.add_vertex(mesh_->point(v));
    out.set_normal(nv, mesh_->normal(v));
    remap[static_cast<std::size_t>(v.idx())] = nv.idx();
  }
  for (auto f : mesh_->faces()) {
    VertexHandle vs[3];
    int i = 0;
    for (auto v : mesh_->fv_range(f))
      vs[i++] = VertexHandle(remap[static_cast<std::size_t>(v.idx())]);
    out.add_face(vs[0], vs[1], vs[2]);
  }
  return out;
}

}  // namespace sculpt::engine
