#pragma once
// Valence-equalizing edge flips inside the domain (Botsch & Kobbelt remeshing): an edge is
// flipped when that brings its four vertices closer to valence 6 (4 on the boundary) and
// the two new triangles are well shaped. Keeps poles from forming where splits meet.

#include <cstddef>
#include <vector>

#include "engine/mesh/adaptive_mesh.h"
#include "engine/ops/domain.h"
#include "engine/ops/scratch.h"

namespace sculpt::engine {

struct FlipOptions {
  float min_normal_dot = 0.5f;  // the two new faces must agree with the old ones this well
  int rounds = 1;
};

struct FlipStats {
  std::size_t edges_flipped = 0;
  std::size_t poles_split = 0;
};

// Buffers flip_edges reuses across calls (scratch.h): the candidate edges and, per round, the
// valence of each vertex and the smallest angle of each face, each computed at most once.
// The per-element arrays grow to the mesh's element counts.
struct FlipScratch {
  std::vector<EdgeHandle> edges;
  PassStamps valence_known;
  std::vector<int> valences;  // by vertex handle index
  PassStamps shape_known;
  std::vector<float> min_angle_cosines;  // by face handle index
  std::vector<VertexHandle> poles;       // split_poles' candidates
  // the crossing check of a flip of coarse faces
  std::vector<FaceHandle> pair_faces;
  std::vector<std::pair<FaceHandle, FaceHandle>> crossed;
  CrossingScratch crossing;
};

// Flips edges with both faces in `domain`. No flip makes a face whose incircle radius
// exceeds that of the detail size `detail` (the level of detail stays met). Does not
// allocate once `scratch` is warm.
FlipStats flip_edges(AdaptiveMesh& mesh, const FaceSet& domain, float detail,
                     const FlipOptions& options, FlipScratch& scratch);

// Splits every interior vertex of `domain` with more than `max_valence` edges (a pole flips
// cannot open: each flip of its edges would make a sliver): its longest edge is halved and
// half of its edges are handed to the new vertex by flips around it, so both end near
// valence 7; relaxation then spreads the two. A flip that would fold the surface stops the
// hand-over. The new faces stay in `domain` (they inherit its mark).
FlipStats split_poles(AdaptiveMesh& mesh, FaceSet& domain, int max_valence, FlipScratch& scratch);

// The same with buffers of its own for the one call (tests, one-off calls).
FlipStats flip_edges(AdaptiveMesh& mesh, const FaceSet& domain, float detail,
                     const FlipOptions& options);

}  // namespace sculpt::engine
