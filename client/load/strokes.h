#pragma once
// Plausible strokes for the load generator, chosen by a seed (docs/load.md, "Strokes").
//
// A stroke is a brush (a tool, a log-uniform radius, a strength, a constant detail size of a
// fraction of the radius, sometimes inverted) and a path: a walk along the unit sphere that
// starts at a uniform random point in a random direction, advances a fraction of the radius
// per dab and turns slowly (a curvature that itself drifts), so it reads like a hand-drawn
// curve that follows the surface. Pressure rises and falls over the stroke. Each dab is
// either a ray from radius 3 toward the centre (it hits whatever the surface has become) or
// the sphere point with its outward normal.
//
// Deterministic: the same seed and options give the same strokes on every platform (own
// generator and distributions; no std:: distributions, whose output is unspecified).

#include <cstdint>
#include <vector>

#include "load/options.h"
#include "sculpt/v1/sculpt.pb.h"

namespace sculpt::load {

// xoshiro256** seeded through splitmix64.
class Rng {
 public:
  explicit Rng(std::uint64_t seed);
  std::uint64_t next();
  // Uniform in [0, 1).
  double uniform();
  // Uniform in [lo, hi) (lo when hi <= lo).
  double uniform(double lo, double hi);
  // Uniform integer in [lo, hi] (inclusive).
  std::uint64_t between(std::uint64_t lo, std::uint64_t hi);

 private:
  std::uint64_t s_[4];
};

// The seed of client `index` of a run seeded with `seed` (splitmix64 of both).
std::uint64_t client_seed(std::uint64_t seed, std::uint64_t index);

// A planned stroke: its begin and its dabs in order (Dab.client_seq left 0: the sender sets
// it), and the pause after its end.
struct PlannedStroke {
  sculpt::v1::BrushSettings brush;
  std::vector<sculpt::v1::StrokeEvent> dabs;
  double pause_ms = 0.0;
};

class StrokeGenerator {
 public:
  StrokeGenerator(std::uint64_t seed, const StrokeOptions& options);
  // The next stroke of the sequence.
  PlannedStroke next();

 private:
  sculpt::v1::BrushTool pick_tool();

  Rng rng_;
  StrokeOptions options_;
};

// Radius of the sphere ray dabs start on (the unit sphere sculpted stays well inside it).
inline constexpr double kRayOriginRadius = 3.0;

}  // namespace sculpt::load
