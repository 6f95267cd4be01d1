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

RelaxStats relax(AdaptiveMesh& mesh, const FaceSet& domain, const RelaxOptions& options);

}  // namespace sculpt::engine
