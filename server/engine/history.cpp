#include "engine/history.h"

#include <algorithm>
#include <cstring>
#include <unordered_set>

namespace sculpt::engine {

void History::push(std::unique_ptr<EditRecord> record) {
  for (const auto& r : redo_) bytes_ -= r->bytes();
  redo_.clear();
  bytes_ += record->bytes();
  undo_.push_back(std::move(record));
  enforce_budget();
}

bool History::undo(AdaptiveMesh& mesh) {
  if (undo_.empty()) return false;
  auto record = std::move(undo_.back());
  undo_.pop_back();
  bytes_ -= record->bytes();
  mesh.undo_edit(*record);  // fills the after-images on first use
  bytes_ += record->bytes();
  redo_.push_back(std::move(record));
  enforce_budget();
  return true;
}

bool History::redo(AdaptiveMesh& mesh) {
  if (redo_.empty()) return false;
  auto record = std::move(redo_.back());
  redo_.pop_back();
  mesh.redo_edit(*record);
  undo_.push_back(std::move(record));
  return true;
}

void History::clear() {
  undo_.clear();
  redo_.clear();
  bytes_ = 0;
}

void History::enforce_budget() {
  // oldest undo steps go first; redo steps are newer than every undo step's state
  while (bytes_ > budget_bytes_ && undo_.size() > 1) {
    bytes_ -= undo_.front()->bytes();
    undo_.pop_front();
  }
}

// ---------------------------------------------------------------------------------------
// SharedHistory

namespace {

VertexImage vertex_image(const TriMesh& m, int i) {
  const VertexHandle v(i);
  return {i, m.vertex(v), m.point(v), m.normal(v), m.status(v).bits()};
}
EdgeImage edge_image(const TriMesh& m, int i) {
  const EdgeHandle e(i);
  return {i, m.edge(e), m.status(e).bits(), m.status(m.halfedge_handle(e, 0)).bits(),
          m.status(m.halfedge_handle(e, 1)).bits()};
}
// bit for bit (the images are plain data)
bool same(const VertexImage& a, const VertexImage& b) {
  return std::memcmp(&a.item, &b.item, sizeof(a.item)) == 0 &&
         std::memcmp(a.point.data(), b.point.data(), sizeof(float) * 3) == 0 &&
         std::memcmp(a.normal.data(), b.normal.data(), sizeof(float) * 3) == 0 &&
         a.status == b.status;
}
bool same(const EdgeImage& a, const EdgeImage& b) {
  return std::memcmp(&a.item, &b.item, sizeof(a.item)) == 0 && a.status == b.status &&
         a.h0_status == b.h0_status && a.h1_status == b.h1_status;
}

constexpr std::uint64_t kVertexKey = 1ull << 32, kEdgeKey = 2ull << 32, kFaceKey = 3ull << 32;

}  // namespace

std::size_t SharedHistory::Segment::bytes() const {
  return record->bytes() + footprint.capacity() * sizeof(footprint[0]) + sizeof(*this);
}

std::uint64_t SharedHistory::stamp_of(Key key) const {
  const auto it = stamps_.find(key);
  return it == stamps_.end() ? 0 : it->second.value;
}

void SharedHistory::add(StepId step, Author author, std::unique_ptr<EditRecord> record,
                        const AdaptiveMesh& mesh) {
  if (record->is_noop() && record->before.n_vertices == mesh.mesh().n_vertices() &&
      record->before.n_edges == mesh.mesh().n_edges() &&
      record->before.n_faces == mesh.mesh().n_faces())
    return;
  auto [it, fresh] = steps_.try_emplace(step);
  Step& s = it->second;
  if (fresh) {
    s.author = author;
    // a new step of an author drops that author's redo steps
    auto& redo = undone_[author];
    while (!redo.empty()) drop_step(redo.back());
    done_[author].push_back(step);
  }
  const std::uint64_t id = next_segment_++;
  Segment& seg = segments_[id];
  seg.step = step;
  // the state the edit left: sizes and live counts, for undo in place
  Images& after = record->after;
  after.n_vertices = mesh.mesh().n_vertices();
  after.n_edges = mesh.mesh().n_edges();
  after.n_faces = mesh.mesh().n_faces();
  after.n_live_faces = mesh.n_live_faces();
  after.n_live_vertices = mesh.n_live_vertices();
  const Images& before = record->before;
  auto touch = [&](Key key) {
    Stamp& st = stamps_[key];
    seg.footprint.emplace_back(key, st.value);
    st.value = id;
    st.changed_by = author;
    ++st.refs;
  };
  // note: what the edit only recorded (a collapse's star, the faces a chunk split moved) is
  // no part of its footprint: nobody's later change of it is a conflict, and undo in place
  // leaves it (EditRecord's touch marks)
  const TriMesh& m = mesh.mesh();
  record->vertex_touch.assign(before.vertices.size(), EditRecord::kChanged);
  record->edge_touch.assign(before.edges.size(), EditRecord::kChanged);
  record->face_touch.assign(before.faces.size(), EditRecord::kChanged);
  for (std::size_t i = 0; i < before.vertices.size(); ++i) {
    const VertexImage& im = before.vertices[i];
    if (same(vertex_image(m, im.idx), im))
      record->vertex_touch[i] = EditRecord::kKept;
    else
      touch(kVertexKey | static_cast<std::uint32_t>(im.idx));
  }
  for (auto i = before.n_vertices; i < after.n_vertices; ++i) touch(kVertexKey | i);
  for (std::size_t i = 0; i < before.edges.size(); ++i) {
    const EdgeImage& im = before.edges[i];
    if (same(edge_image(m, im.idx), im))
      record->edge_touch[i] = EditRecord::kKept;
    else
      touch(kEdgeKey | static_cast<std::uint32_t>(im.idx));
  }
  for (auto i = before.n_edges; i < after.n_edges; ++i) touch(kEdgeKey | i);
  for (std::size_t i = 0; i < before.faces.size(); ++i) {
    const FaceImage& im = before.faces[i];
    const FaceHandle f(im.idx);
    if (std::memcmp(&m.face(f), &im.item, sizeof(im.item)) == 0 && m.status(f).bits() == im.status)
      record->face_touch[i] = mesh.chunk_of(f) == im.chunk ? EditRecord::kKept : EditRecord::kMoved;
    else
      touch(kFaceKey | static_cast<std::uint32_t>(im.idx));
  }
  for (auto i = before.n_faces; i < after.n_faces; ++i) touch(kFaceKey | i);
  seg.footprint.shrink_to_fit();
  seg.record = std::move(record);
  s.segments.push_back(id);
  bytes_ += seg.bytes() + seg.footprint.size() * kStampBytes;
  exact_.push_back(id);
  exact_undone_.clear();
  enforce_budget();
}

void SharedHistory::close(StepId step) {
  const auto it = steps_.find(step);
  if (it == steps_.end()) return;
  it->second.closed = true;
  enforce_budget();
}

bool SharedHistory::check(const Step& step, bool undo, std::vector<Author>& changed_by) const {
  std::unordered_map<Key, std::uint64_t> overlay;  // stamps as the earlier parts leave them
  std::unordered_set<Author> seen;
  std::vector<std::pair<std::uint64_t, Author>> conflicts;  // (stamp, author), for the order
  const auto visit = [&](std::uint64_t id) {
    const Segment& seg = segments_.at(id);
    for (const auto& [key, before] : seg.footprint) {
      const auto o = overlay.find(key);
      const std::uint64_t now = o != overlay.end() ? o->second : stamp_of(key);
      const std::uint64_t want = undo ? id : before;
      if (now != want) {
        const auto st = stamps_.find(key);
        const Author who = st == stamps_.end() ? 0 : st->second.changed_by;
        if (seen.insert(who).second) conflicts.emplace_back(now, who);
      }
      overlay[key] = undo ? before : id;
    }
  };
  if (undo)
    for (auto it = step.segments.rbegin(); it != step.segments.rend(); ++it) visit(*it);
  else
    for (const std::uint64_t id : step.segments) visit(id);
  std::sort(conflicts.begin(), conflicts.end(), [](const auto& a, const auto& b) {
    return a.first > b.first || (a.first == b.first && a.second < b.second);
  });
  for (const auto& c : conflicts) changed_by.push_back(c.second);
  return conflicts.empty();
}

SharedUndoResult SharedHistory::undo(Author author, AdaptiveMesh& mesh) {
  SharedUndoResult result;
  auto& done = done_[author];
  if (done.empty()) return result;
  const StepId id = done.back();
  Step& step = steps_.at(id);
  if (!step.closed) return result;
  if (!check(step, /*undo=*/true, result.changed_by)) {
    result.kind = SharedUndoResult::Kind::kConflict;
    return result;
  }
  for (auto it = step.segments.rbegin(); it != step.segments.rend(); ++it) {
    Segment& seg = segments_.at(*it);
    bytes_ -= seg.bytes();
    if (author == 0 && !exact_.empty() && exact_.back() == *it) {
      mesh.undo_edit(*seg.record);
      exact_.pop_back();
      exact_undone_.push_back(*it);
    } else {
      EditRecord::undo_in_place(*seg.record, mesh);
      exact_.clear();
      exact_undone_.clear();
    }
    bytes_ += seg.bytes();
    for (const auto& [key, before] : seg.footprint) {
      Stamp& st = stamps_.at(key);
      st.value = before;
      st.changed_by = author;
    }
  }
  step.undone = true;
  done.pop_back();
  undone_[author].push_back(id);
  result.kind = SharedUndoResult::Kind::kDone;
  enforce_budget();
  return result;
}

SharedUndoResult SharedHistory::redo(Author author, AdaptiveMesh& mesh) {
  SharedUndoResult result;
  auto& undone = undone_[author];
  if (undone.empty()) return result;
  const StepId id = undone.back();
  Step& step = steps_.at(id);
  if (!check(step, /*undo=*/false, result.changed_by)) {
    result.kind = SharedUndoResult::Kind::kConflict;
    return result;
  }
  for (const std::uint64_t sid : step.segments) {
    Segment& seg = segments_.at(sid);
    if (author == 0 && !exact_undone_.empty() && exact_undone_.back() == sid) {
      mesh.redo_edit(*seg.record);
      exact_undone_.pop_back();
      exact_.push_back(sid);
    } else {
      EditRecord::redo_in_place(*seg.record, mesh);
      exact_.clear();
      exact_undone_.clear();
    }
    for (const auto& [key, before] : seg.footprint) {
      Stamp& st = stamps_.at(key);
      st.value = sid;
      st.changed_by = author;
    }
  }
  step.undone = false;
  undone.pop_back();
  done_[author].push_back(id);
  result.kind = SharedUndoResult::Kind::kDone;
  return result;
}

void SharedHistory::forget(std::vector<std::uint64_t>& chain, std::uint64_t segment) {
  // note: the states below a forgotten link cannot be reached in stack order any more
  const auto it = std::find(chain.begin(), chain.end(), segment);
  if (it != chain.end()) chain.erase(chain.begin(), it + 1);
}

void SharedHistory::drop_step(StepId id) {
  const auto it = steps_.find(id);
  if (it == steps_.end()) return;
  Step& step = it->second;
  for (const std::uint64_t sid : step.segments) {
    Segment& seg = segments_.at(sid);
    bytes_ -= seg.bytes() + seg.footprint.size() * kStampBytes;
    for (const auto& [key, before] : seg.footprint) {
      const auto st = stamps_.find(key);
      if (--st->second.refs == 0) stamps_.erase(st);
    }
    forget(exact_, sid);
    forget(exact_undone_, sid);
    segments_.erase(sid);
  }
  std::erase(step.undone ? undone_[step.author] : done_[step.author], id);
  steps_.erase(it);
}

void SharedHistory::enforce_budget() {
  // oldest closed steps first; the newest step and open ones stay
  while (bytes_ > budget_bytes_ && steps_.size() > 1) {
    StepId oldest = 0;
    bool found = false;
    for (auto it = steps_.begin(); it != std::prev(steps_.end()); ++it)
      if (it->second.closed) {
        oldest = it->first;
        found = true;
        break;
      }
    if (!found) return;
    drop_step(oldest);
  }
}

void SharedHistory::clear() {
  segments_.clear();
  steps_.clear();
  done_.clear();
  undone_.clear();
  stamps_.clear();
  exact_.clear();
  exact_undone_.clear();
  bytes_ = 0;
}

std::size_t SharedHistory::undo_depth(Author author) const {
  const auto it = done_.find(author);
  return it == done_.end() ? 0 : it->second.size();
}

std::size_t SharedHistory::redo_depth(Author author) const {
  const auto it = undone_.find(author);
  return it == undone_.end() ? 0 : it->second.size();
}

// ---------------------------------------------------------------------------------------
// EditRecord out of stack order (see edit_record.h)

// note: EditRecord is AdaptiveMesh's friend: these are the one place outside the mesh that
// writes its arrays, and they write only what the record names

void EditRecord::rebuild_chunks(const EditRecord& r, AdaptiveMesh& am,
                                std::vector<ChunkId> chunks) {
  TriMesh& m = *am.mesh_;
  std::sort(chunks.begin(), chunks.end());
  chunks.erase(std::unique(chunks.begin(), chunks.end()), chunks.end());
  std::vector<FaceHandle> faces;
  for (const ChunkId id : chunks) {
    if (id == kNoChunk) continue;
    faces.clear();
    if (static_cast<std::size_t>(id) < am.chunks_.id_count()) faces = am.chunks_.at(id).faces;
    for (const auto& im : r.before.chunks)
      if (im.id == id) faces.insert(faces.end(), im.faces.begin(), im.faces.end());
    for (const auto& im : r.before.faces) faces.push_back(FaceHandle(im.idx));
    for (const auto& im : r.after.faces) faces.push_back(FaceHandle(im.idx));
    std::erase_if(faces, [&](FaceHandle f) {
      return static_cast<std::size_t>(f.idx()) >= m.n_faces() || m.status(f).deleted() ||
             am.chunk_of(f) != id;
    });
    // note: ascending handle order, whatever order the members came in: deterministic
    std::sort(faces.begin(), faces.end());
    faces.erase(std::unique(faces.begin(), faces.end()), faces.end());
    const bool was_alive = am.chunks_.is_alive(id);
    if (faces.empty() && !was_alive) continue;
    Aabb box;
    for (FaceHandle f : faces) box.expand(am.face_bounds(f));
    const std::size_t live = faces.size();
    am.chunks_.restore(id, live > 0, std::move(faces), live, box);
    am.mark_dirty(id);
  }
}

void EditRecord::cover_vertex(AdaptiveMesh& am, int idx) {
  const TriMesh& m = *am.mesh_;
  const VertexHandle v(idx);
  if (static_cast<std::size_t>(idx) >= m.n_vertices() || m.status(v).deleted()) return;
  Aabb point_box;
  point_box.expand(m.point(v));
  for (FaceHandle f : faces_around(m, v)) {
    const ChunkId id = am.chunk_of(f);
    if (!am.chunks_.at(id).bounds.contains(point_box)) am.chunks_.grow(id, point_box);
    am.mark_dirty(id);
  }
}

namespace {

bool touched(const std::vector<std::uint8_t>& touch, std::size_t i) {
  return i >= touch.size() || touch[i] == EditRecord::kChanged;
}

}  // namespace

void EditRecord::undo_in_place(EditRecord& r, AdaptiveMesh& am) {
  TriMesh& m = *am.mesh_;
  Images& before = r.before;
  Images& after = r.after;
  if (!r.has_after) {
    // the state the edit left, for redo: its elements hold it still (the precondition)
    after.vertices.clear();
    after.edges.clear();
    after.faces.clear();
    after.chunks.clear();
    for (const auto& im : before.vertices) after.vertices.push_back(vertex_image(m, im.idx));
    for (auto i = before.n_vertices; i < after.n_vertices; ++i)
      after.vertices.push_back(vertex_image(m, static_cast<int>(i)));
    for (const auto& im : before.edges) after.edges.push_back(edge_image(m, im.idx));
    for (auto i = before.n_edges; i < after.n_edges; ++i)
      after.edges.push_back(edge_image(m, static_cast<int>(i)));
    auto face_image = [&](int i) {
      const FaceHandle f(i);
      return FaceImage{i, m.face(f), m.status(f).bits(), am.chunk_of(f)};
    };
    for (const auto& im : before.faces) after.faces.push_back(face_image(im.idx));
    for (auto i = before.n_faces; i < after.n_faces; ++i)
      after.faces.push_back(face_image(static_cast<int>(i)));
    r.has_after = true;
  }
  // the chunks whose members change: those the edit recorded, and those of its faces now
  // and before
  std::vector<ChunkId> chunks;
  for (const auto& im : before.chunks) chunks.push_back(im.id);
  for (const auto& im : after.faces) chunks.push_back(im.chunk);
  for (const auto& im : before.faces) chunks.push_back(im.chunk);

  for (std::size_t i = 0; i < before.vertices.size(); ++i)
    if (touched(r.vertex_touch, i)) before.vertices[i].write_to(m);
  for (std::size_t i = 0; i < before.edges.size(); ++i)
    if (touched(r.edge_touch, i)) before.edges[i].write_to(m);
  for (std::size_t i = 0; i < before.faces.size(); ++i) {
    const FaceImage& im = before.faces[i];
    const FaceHandle f(im.idx);
    if (touched(r.face_touch, i)) {
      m.face(f) = im.item;
      m.status(f).set_bits(im.status);
      m.property(am.chunk_prop_, f) = im.chunk;
    } else if (r.face_touch[i] == kMoved && am.chunk_of(f) == after.faces[i].chunk) {
      m.property(am.chunk_prop_, f) = im.chunk;
    }
  }
  // what the edit appended: marked deleted, in place
  for (auto i = before.n_vertices; i < after.n_vertices; ++i)
    m.status(VertexHandle(static_cast<int>(i))).set_deleted(true);
  for (auto i = before.n_edges; i < after.n_edges; ++i) {
    const EdgeHandle e(static_cast<int>(i));
    m.status(e).set_deleted(true);
    m.status(m.halfedge_handle(e, 0)).set_deleted(true);
    m.status(m.halfedge_handle(e, 1)).set_deleted(true);
  }
  for (auto i = before.n_faces; i < after.n_faces; ++i)
    m.status(FaceHandle(static_cast<int>(i))).set_deleted(true);
  am.n_live_faces_ -= after.n_live_faces - before.n_live_faces;
  am.n_live_vertices_ -= after.n_live_vertices - before.n_live_vertices;
  rebuild_chunks(r, am, std::move(chunks));
  for (std::size_t i = 0; i < before.vertices.size(); ++i)
    if (touched(r.vertex_touch, i)) cover_vertex(am, before.vertices[i].idx);
}

void EditRecord::redo_in_place(EditRecord& r, AdaptiveMesh& am) {
  TriMesh& m = *am.mesh_;
  const Images& after = r.after;
  const std::size_t nv = m.n_vertices(), ne = m.n_edges(), nf = m.n_faces();
  std::vector<ChunkId> chunks;
  for (const auto& im : r.before.chunks) chunks.push_back(im.id);
  for (const auto& im : after.faces) {
    chunks.push_back(im.chunk);
    if (static_cast<std::size_t>(im.idx) < nf) chunks.push_back(am.chunk_of(FaceHandle(im.idx)));
  }
  // note: the engine's own undo (stack order) truncated what the edit appended; slots made
  // here get fresh scratch properties: zero them so stamps stay valid
  m.resize(std::max(nv, after.n_vertices), std::max(ne, after.n_edges),
           std::max(nf, after.n_faces));
  for (auto i = nv; i < m.n_vertices(); ++i) {
    const VertexHandle v(static_cast<int>(i));
    m.property(am.vertex_mark_prop_, v) = 0;
    m.property(am.stale_prop_, v) = 0;
    m.property(am.vertex_journal_prop_, v) = 0;
  }
  for (auto i = ne; i < m.n_edges(); ++i) {
    const EdgeHandle e(static_cast<int>(i));
    m.property(am.edge_mark_prop_, e) = 0;
    m.property(am.edge_journal_prop_, e) = 0;
  }
  for (auto i = nf; i < m.n_faces(); ++i) {
    const FaceHandle f(static_cast<int>(i));
    m.property(am.face_mark_prop_, f) = 0;
    m.property(am.face_journal_prop_, f) = 0;
  }
  // note: after.* list the before-images' elements first, in the same order, then the
  // appended ones (always written)
  for (std::size_t i = 0; i < after.vertices.size(); ++i)
    if (touched(r.vertex_touch, i)) after.vertices[i].write_to(m);
  for (std::size_t i = 0; i < after.edges.size(); ++i)
    if (touched(r.edge_touch, i)) after.edges[i].write_to(m);
  for (std::size_t i = 0; i < after.faces.size(); ++i) {
    const FaceImage& im = after.faces[i];
    const FaceHandle f(im.idx);
    if (touched(r.face_touch, i)) {
      m.face(f) = im.item;
      m.status(f).set_bits(im.status);
      m.property(am.chunk_prop_, f) = im.chunk;
    } else if (r.face_touch[i] == kMoved && am.chunk_of(f) == r.before.faces[i].chunk) {
      m.property(am.chunk_prop_, f) = im.chunk;
    }
  }
  am.n_live_faces_ += after.n_live_faces - r.before.n_live_faces;
  am.n_live_vertices_ += after.n_live_vertices - r.before.n_live_vertices;
  rebuild_chunks(r, am, std::move(chunks));
  for (std::size_t i = 0; i < after.vertices.size(); ++i)
    if (touched(r.vertex_touch, i)) cover_vertex(am, after.vertices[i].idx);
}

}  // namespace sculpt::engine
