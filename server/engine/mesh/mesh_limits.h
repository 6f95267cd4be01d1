#pragma once
// The bounds every mesh reader enforces on untrusted input (mesh_io.h, mesh_bytes.h):
// counts past them are refused before anything is allocated.

#include <cstddef>
#include <cstdint>

namespace sculpt::engine {

// The largest coordinate magnitude a mesh from outside may have, world units. Finite is not
// enough: +-3e38 is finite but its bounding box's extent (6e38) is not, nor is the session
// grid built on it, and squared lengths overflow float far earlier (at 1.8e19). Within
// +-1e9 every product of up to four lengths the engine forms stays finite in float.
inline constexpr float kMaxCoordinate = 1e9f;

struct MeshLimits {
  // more triangles than this (after fan-triangulating polygons) -> kResourceExhausted
  std::size_t max_input_faces = 20'000'000;
  // more vertices than this (used or not) -> kResourceExhausted
  std::size_t max_input_vertices = 60'000'000;
  // a larger file is rejected before it is read (the whole file is read into memory)
  std::uint64_t max_file_bytes = std::uint64_t{4} << 30;
};

}  // namespace sculpt::engine
