#pragma once
// The relaxation operator, paper section 3.1 step 6: each interior vertex of the domain
// moves toward its 1-ring centroid with the component along its normal removed, so
// repeated strokes neither shrink nor deform the shape.

#include <cstddef>
#include <utility>
#include <vector>

#include "engine/mesh/adaptive_mesh.h"
#include "engine/ops/domain.h"

namespace sculpt::engine {

struct RelaxOptions {
  float strength = 0.5f;  // fraction of the tangential step per iteration, 0..1
  int iterations = 1;
};

struct RelaxStats {
  std::size_t vertices_moved = 0;
};

// Buffers relax reuses across calls (scratch.h): the vertices it moves, their targets and
// start positions, and for the untangling step the faces around them and the pairs that
// cross.
struct RelaxScratch {
  std::vector<VertexHandle> vertices;
  std::vector<Vec3> targets;
  std::vector<std::pair<int, Vec3>> start;  // handle index, position before; ascending
  std::vector<FaceHandle> faces;
  std::vector<std::pair<FaceHandle, FaceHandle>> pairs, crossed_before;
  CrossingScratch crossing;
};

// Relaxes the interior vertices of `domain`. A move is shortened (half, quarter) or skipped
// when it would fold a face or grow a face past the incircle radius of detail size
// `detail`, so relaxation never undoes the level of detail. Does not allocate once
// `scratch` is warm.
RelaxStats relax(AdaptiveMesh& mesh, const FaceSet& domain, float detail,
                 const RelaxOptions& options, RelaxScratch& scratch);

// The same with buffers of its own for the one call (tests, one-off calls).
RelaxStats relax(AdaptiveMesh& mesh, const FaceSet& domain, float detail,
                 const RelaxOptions& options);

}  // namespace sculpt::engine
