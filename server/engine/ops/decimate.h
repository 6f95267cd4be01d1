#pragma once
// The decimation operator, the paper's future work (section 5): collapses edges of the
// domain far below the detail size, only where the collapse keeps the mesh manifold (link
// condition), moves no boundary, flips no face and makes no edge longer than the detail.

#include <cstddef>

#include "engine/mesh/adaptive_mesh.h"
#include "engine/ops/domain.h"

namespace sculpt::engine {

struct DecimateOptions {
  // Collapse edges shorter than collapse_ratio * detail. A fresh 1:4 split of a face just
  // above the threshold leaves edges near detail / 2, so this stays well below one half.
  float collapse_ratio = 0.3f;
  int max_valence = 9;          // refuse collapses that would make a pole
  float min_normal_dot = 0.2f;  // cosine bound between a face normal before and after
};

struct DecimateStats {
  std::size_t edges_collapsed = 0;
};

// Collapses short edges with both faces in `domain`, shortest first.
DecimateStats decimate(AdaptiveMesh& mesh, FaceSet& domain, float detail,
                       const DecimateOptions& options);

}  // namespace sculpt::engine
