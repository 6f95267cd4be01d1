#pragma once
// Shared builders and checks for engine tests: standard brushes and strokes, seeded random
// dabs, and the invariant check run after every change.

#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "engine/brush.h"
#include "engine/mesh/adaptive_mesh.h"
#include "engine/mesh/invariants.h"
#include "engine/sculptor.h"

namespace sculpt::test {

// The standard scenario's brush: Draw, radius 0.1, strength 0.5, constant detail 0.01.
engine::BrushSettings standard_brush();

// A surface-point dab at `p` with normal `n`.
engine::Dab point_dab(const engine::Vec3& p, const engine::Vec3& n, float pressure = 1.0f);

// The standard stroke's dab i of 128: on the unit sphere, great circle in the xz-plane.
engine::Dab standard_dab(int i);

// Runs one whole stroke of the standard scenario on `s`; checks every status.
void run_standard_stroke(engine::Sculptor& s,
                         const engine::BrushSettings& brush = standard_brush());

// gtest assertion helper: the mesh passes every invariant (closed when expect_closed) and
// has Euler characteristic `euler`.
::testing::AssertionResult mesh_is_valid(const engine::AdaptiveMesh& mesh, long euler,
                                         bool expect_closed);

// Largest incircle radius / threshold(detail) over live faces meeting any of the balls.
float max_incircle_ratio(const engine::AdaptiveMesh& mesh,
                         const std::vector<engine::BrushSphere>& spheres, float detail);

// A random point on the live surface (uniform over faces by index, then barycentric) and
// that face's unit normal.
struct SurfaceSample {
  engine::Vec3 point, normal;
};
SurfaceSample random_surface_point(const engine::AdaptiveMesh& mesh, std::mt19937& rng);

}  // namespace sculpt::test
