#pragma once
// Valence-equalizing edge flips inside the domain (Botsch & Kobbelt remeshing): an edge is
// flipped when that brings its four vertices closer to valence 6 (4 on the boundary) and
// the two new triangles are well shaped. Keeps poles from forming where splits meet.

#include <cstddef>

#include "engine/mesh/adaptive_mesh.h"
#include "engine/ops/domain.h"

namespace sculpt::engine {

struct FlipOptions {
  float min_normal_dot = 0.5f;  // the two new faces must agree with the old ones this well
  int rounds = 1;
};

struct FlipStats {
  std::size_t edges_flipped = 0;
};

// Flips edges with both faces in `domain`. No flip makes a face whose incircle radius
// exceeds that of the detail size `detail` (the level of detail stays met).
FlipStats flip_edges(AdaptiveMesh& mesh, const FaceSet& domain, float detail,
                     const FlipOptions& options);

}  // namespace sculpt::engine
