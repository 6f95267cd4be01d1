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
