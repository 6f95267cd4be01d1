#pragma once
// The OpenMesh kernel every engine module works on, and the handle vocabulary.
//
// note: OpenMesh's garbage_collection() renumbers every handle. The engine runs it only in
// AdaptiveMesh::compact(), a defined point outside strokes; between compactions deleted
// elements stay in the arrays (flagged), so handles are stable ids for history, chunk
// membership and replay.

#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>

namespace sculpt::engine {

struct MeshTraits : OpenMesh::DefaultTraits {
  using Point = OpenMesh::Vec3f;
  using Normal = OpenMesh::Vec3f;
  VertexAttributes(OpenMesh::Attributes::Status | OpenMesh::Attributes::Normal);
  HalfedgeAttributes(OpenMesh::Attributes::Status | OpenMesh::Attributes::PrevHalfedge);
  EdgeAttributes(OpenMesh::Attributes::Status);
  FaceAttributes(OpenMesh::Attributes::Status);
};

using TriMesh = OpenMesh::TriMesh_ArrayKernelT<MeshTraits>;
using Vec3 = OpenMesh::Vec3f;
using VertexHandle = OpenMesh::VertexHandle;
using HalfedgeHandle = OpenMesh::HalfedgeHandle;
using EdgeHandle = OpenMesh::EdgeHandle;
using FaceHandle = OpenMesh::FaceHandle;

}  // namespace sculpt::engine

namespace sculpt::engine {

// Inline topology walks for the per-dab path, usable with range-for. OpenMesh's circulators
// call the non-inline ArrayKernel::is_valid_handle on every step (a fifth of a dab's
// instructions in a profile); these use only the inline kernel accessors. They assume a
// live, manifold neighbourhood (deleted elements are never walked from live ones).

namespace walk {

struct End {};

// Outgoing halfedges of a vertex, rotating around it: each next one is next(opposite(h)),
// so consecutive halfedges bound consecutive faces.
class OutgoingIter {
 public:
  OutgoingIter(const TriMesh& m, HalfedgeHandle start) : m_(&m), h_(start), start_(start) {}
  HalfedgeHandle operator*() const { return h_; }
  OutgoingIter& operator++() {
    h_ = m_->next_halfedge_handle(m_->opposite_halfedge_handle(h_));
    if (h_ == start_) h_ = HalfedgeHandle();
    return *this;
  }
  bool operator!=(End) const { return h_.is_valid(); }

 private:
  const TriMesh* m_;
  HalfedgeHandle h_, start_;
};

struct OutgoingRange {
  const TriMesh& m;
  VertexHandle v;
  OutgoingIter begin() const { return OutgoingIter(m, m.halfedge_handle(v)); }
  End end() const { return {}; }
};

// Faces around a vertex (boundary gaps skipped), in the same rotation.
class FaceIter {
 public:
  FaceIter(const TriMesh& m, HalfedgeHandle start) : it_(m, start), m_(&m) { skip(); }
  FaceHandle operator*() const { return m_->face_handle(*it_); }
  FaceIter& operator++() {
    ++it_;
    skip();
    return *this;
  }
  bool operator!=(End e) const { return it_ != e; }

 private:
  void skip() {
    while (it_ != End{} && !m_->face_handle(*it_).is_valid()) ++it_;
  }
  OutgoingIter it_;
  const TriMesh* m_;
};

struct FaceRange {
  const TriMesh& m;
  VertexHandle v;
  FaceIter begin() const { return FaceIter(m, m.halfedge_handle(v)); }
  End end() const { return {}; }
};

// Neighbours of a vertex, in the same rotation.
class NeighbourIter {
 public:
  NeighbourIter(const TriMesh& m, HalfedgeHandle start) : it_(m, start), m_(&m) {}
  VertexHandle operator*() const { return m_->to_vertex_handle(*it_); }
  NeighbourIter& operator++() {
    ++it_;
    return *this;
  }
  bool operator!=(End e) const { return it_ != e; }

 private:
  OutgoingIter it_;
  const TriMesh* m_;
};

struct NeighbourRange {
  const TriMesh& m;
  VertexHandle v;
  NeighbourIter begin() const { return NeighbourIter(m, m.halfedge_handle(v)); }
  End end() const { return {}; }
};

}  // namespace walk

inline walk::OutgoingRange outgoing(const TriMesh& m, VertexHandle v) { return {m, v}; }
inline walk::FaceRange faces_around(const TriMesh& m, VertexHandle v) { return {m, v}; }
inline walk::NeighbourRange neighbours(const TriMesh& m, VertexHandle v) { return {m, v}; }

// Number of edges at `v`.
inline int valence(const TriMesh& m, VertexHandle v) {
  int n = 0;
  for (HalfedgeHandle h : outgoing(m, v)) {
    (void)h;
    ++n;
  }
  return n;
}

// The three halfedges of face `f`, from its halfedge handle on, and their to-vertices.
struct FaceHalfedges {
  HalfedgeHandle h[3];
  const HalfedgeHandle* begin() const { return h; }
  const HalfedgeHandle* end() const { return h + 3; }
};
inline FaceHalfedges face_halfedges(const TriMesh& m, FaceHandle f) {
  const HalfedgeHandle a = m.halfedge_handle(f), b = m.next_halfedge_handle(a);
  return {{a, b, m.next_halfedge_handle(b)}};
}

struct FaceVertices {
  VertexHandle v[3];
  const VertexHandle* begin() const { return v; }
  const VertexHandle* end() const { return v + 3; }
};
inline FaceVertices face_vertices(const TriMesh& m, FaceHandle f) {
  const FaceHalfedges hs = face_halfedges(m, f);
  return {{m.to_vertex_handle(hs.h[0]), m.to_vertex_handle(hs.h[1]), m.to_vertex_handle(hs.h[2])}};
}

// The corner positions of face `f`, in its orientation.
struct FacePoints {
  Vec3 p[3];
};
inline FacePoints face_points(const TriMesh& m, FaceHandle f) {
  const FaceVertices v = face_vertices(m, f);
  return {{m.point(v.v[0]), m.point(v.v[1]), m.point(v.v[2])}};
}

}  // namespace sculpt::engine
