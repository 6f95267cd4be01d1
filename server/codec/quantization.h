#pragma once
// The session's quantization grid: one cube, fixed for the life of a session, on which every
// chunk's positions are quantized (DESIGN.md, "Data flow": the codec step).
//
// Why one grid: Draco quantizes POSITION to integers q = round((p - origin) * (2^bits - 1) /
// range). When every chunk uses the same origin and range, a vertex shared by two chunks
// maps to the same integer in both, so it decodes to the same float bits in both: no cracks
// between chunks (measured when the codec was chosen: 109/109 shared vertices
// bit-identical; with per-chunk boxes 0/109; tests/unit/codec/chunk_codec_test.cpp,
// SharedBoundaryVerticesDecodeBitIdentically).
//
// Precision: the step is range / (2^position_bits - 1) world units per axis; a decoded
// position is within step / 2 of the input on each axis, so within sqrt(3) * step / 2 in
// distance (max_position_error). With range 2.2 and 14 bits: step 1.34e-4, error <= 1.16e-4.
// Above about 22 bits the float32 output can no longer resolve the step.
//
// Positions outside the cube are not rejected by Draco, only coded with more bits (3.6x the
// size, measured); encode_chunk refuses them so that the caller re-grids (a new session grid
// means re-encoding every chunk: the grid belongs in the snapshot).

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace sculpt::codec {

struct QuantizationGrid {
  float origin[3] = {0.0f, 0.0f, 0.0f};  // world units: the cube's minimum corner
  float range = 1.0f;                    // world units: the cube's edge length, finite, > 0
  int position_bits = 14;                // bits per position axis, in [1, 30]
  int normal_bits = 10;                  // octahedral normal bits, in [2, 30]
};

inline constexpr int kMinPositionBits = 1;
inline constexpr int kMaxPositionBits = 30;  // Draco's limit
inline constexpr int kMinNormalBits = 2;
inline constexpr int kMaxNormalBits = 30;  // Draco's limit

// True when the grid can be used for encoding: finite origin, finite range > 0, bits within
// the limits above.
inline bool is_valid(const QuantizationGrid& grid) {
  for (const float o : grid.origin) {
    if (!std::isfinite(o)) return false;
  }
  return std::isfinite(grid.range) && grid.range > 0.0f &&
         std::isfinite(grid.origin[0] + grid.range) && std::isfinite(grid.origin[1] + grid.range) &&
         std::isfinite(grid.origin[2] + grid.range) && grid.position_bits >= kMinPositionBits &&
         grid.position_bits <= kMaxPositionBits && grid.normal_bits >= kMinNormalBits &&
         grid.normal_bits <= kMaxNormalBits;
}

// The quantization step in world units: range / (2^position_bits - 1).
inline double position_step(const QuantizationGrid& grid) {
  return static_cast<double>(grid.range) /
         static_cast<double>((std::uint64_t{1} << grid.position_bits) - 1);
}

// The largest distance between an input position inside the grid and its decoded value:
// sqrt(3) * step / 2 (float rounding of the decoded value comes on top, a few ulps).
inline double max_position_error(const QuantizationGrid& grid) {
  return std::sqrt(3.0) * 0.5 * position_step(grid);
}

// True when (x, y, z) lies in the closed cube [origin, origin + range] on every axis. NaN and
// infinities are never contained.
inline bool contains(const QuantizationGrid& grid, float x, float y, float z) {
  const float p[3] = {x, y, z};
  for (int k = 0; k < 3; ++k) {
    // note: written so that NaN compares false and is rejected
    if (!(p[k] >= grid.origin[k] && p[k] <= grid.origin[k] + grid.range)) return false;
  }
  return true;
}

// A grid for a session whose mesh starts inside the box [min, max] (world units): a cube
// centred on the box whose edge is `headroom` times the box's largest extent (default 2: the
// sculpt may grow the shape to twice its size before the session must re-grid), never
// smaller than `min_range`. Bits are the struct defaults unless given. Preconditions: min and
// max finite, min <= max per axis, headroom >= 1, min_range > 0; otherwise the result is not
// is_valid() (non-finite input) or is clamped (headroom below 1 counts as 1).
inline QuantizationGrid grid_for_bounds(const float min[3], const float max[3],
                                        float headroom = 2.0f, float min_range = 1e-3f,
                                        int position_bits = 14, int normal_bits = 10) {
  QuantizationGrid grid;
  grid.position_bits = position_bits;
  grid.normal_bits = normal_bits;
  float extent = 0.0f;
  for (int k = 0; k < 3; ++k) extent = std::max(extent, max[k] - min[k]);
  const float range = std::max(extent * std::max(headroom, 1.0f), min_range);
  for (int k = 0; k < 3; ++k) grid.origin[k] = 0.5f * (min[k] + max[k]) - 0.5f * range;
  grid.range = range;
  // note: float rounding of the centre may leave max[k] a few ulps outside; widen until the
  // box is really contained (at most a couple of iterations)
  for (int attempt = 0; attempt < 4 && std::isfinite(grid.range); ++attempt) {
    if (contains(grid, min[0], min[1], min[2]) && contains(grid, max[0], max[1], max[2])) break;
    grid.range = std::nextafter(grid.range * (1.0f + 1e-6f), INFINITY);
    for (int k = 0; k < 3; ++k) grid.origin[k] = std::nextafter(grid.origin[k], -INFINITY);
  }
  return grid;
}

}  // namespace sculpt::codec
