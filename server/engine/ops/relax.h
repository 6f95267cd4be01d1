#pragma once
// The relaxation operator, paper section 3.1 step 6: each interior vertex of the domain
// moves toward its 1-ring centroid with the component along its normal removed, so
// repeated strokes neither shrink nor deform the shape.

#include <cstddef>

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

// Relaxes the interior vertices of `domain`. A move is shortened (half, quarter) or skipped
// when it would fold a face or grow a face past the incircle radius of detail size
// `detail`, so relaxation never undoes the level of detail.
RelaxStats relax(AdaptiveMesh& mesh, const FaceSet& domain, float detail,
                 const RelaxOptions& options);

}  // namespace sculpt::engine
