#pragma once
// Domain selection, paper section 3.1 steps 1-3.

#include <cstdint>
#include <utility>
#include <vector>

#include "engine/mesh/adaptive_mesh.h"
#include "engine/mesh/surface_quality.h"

namespace sculpt::engine {

// A set of faces: the listed faces whose mark equals `mark`. Faces that split_edge creates
// from a member inherit the mark, so operators append them to `faces` as they go.
struct FaceSet {
  std::uint32_t mark = 0;
  std::vector<FaceHandle> faces;

  void reset(AdaptiveMesh& mesh) {
    mark = mesh.new_mark();
    faces.clear();
  }
  bool contains(const AdaptiveMesh& mesh, FaceHandle f) const { return mesh.face_marked(f, mark); }
  // Adds `f` unless present.
  void insert(AdaptiveMesh& mesh, FaceHandle f) {
    if (mesh.face_marked(f, mark)) return;
    mesh.set_face_mark(f, mark);
    faces.push_back(f);
  }
};

struct DomainOptions {
  int pole_valence = 9;  // a vertex with more edges than this is a pole (paper: 9)
  int pole_rings = 2;    // how far outside the sculpt domain poles are looked for
};

// Step 1: every live face with any part inside the brush ball (big faces included).
void select_sculpt_domain(AdaptiveMesh& mesh, const Vec3& center, float radius, FaceSet& out);

// Step 2: `sculpt` plus the faces around pole vertices found within `pole_rings` vertex
// rings outside it (paper figure 11). Returns the number of poles found. Step 3 (the
// relaxation domain) reuses this set.
int select_subdivision_domain(AdaptiveMesh& mesh, const FaceSet& sculpt,
                              const DomainOptions& options, FaceSet& out);

// Vertices of `domain` whose every incident face is in `domain` and which are not on the
// mesh boundary: the vertices an operator may move without changing a face outside it.
// In first-seen order over domain.faces (deterministic for a given domain).
void interior_vertices(AdaptiveMesh& mesh, const FaceSet& domain, std::vector<VertexHandle>& out);

// Buffers crossing_pairs reuses across calls (ops/scratch.h): the candidate faces and the
// pair search over them.
struct CrossingScratch {
  std::vector<FaceHandle> near;
  PairScratch pairs;
};

// The pairs of faces that intersect (faces_intersect, surface_quality.h), one of them in
// `faces` (ascending, distinct handles), each with the lower handle first, into `pairs`
// (cleared; a pair may be listed twice). The other face is any face of the mesh: the
// candidates are the faces in the ball around the box of `faces` (the fold guards compare
// a face with its neighbours only; a pleat two rings wide passes them and crosses the
// surface). Does not allocate once `scratch` is warm. Cost: the faces in that ball, a box
// tree over them and a query per face of `faces`.
void crossing_pairs(const AdaptiveMesh& mesh, const std::vector<FaceHandle>& faces,
                    CrossingScratch& scratch,
                    std::vector<std::pair<FaceHandle, FaceHandle>>& pairs);

}  // namespace sculpt::engine
