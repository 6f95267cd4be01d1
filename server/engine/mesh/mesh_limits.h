#pragma once
// The bounds every mesh reader enforces on untrusted input (mesh_io.h, mesh_bytes.h):
// counts past them are refused before anything is allocated.

#include <cstddef>
#include <cstdint>

namespace sculpt::engine {

struct MeshLimits {
  // more triangles than this (after fan-triangulating polygons) -> kResourceExhausted
  std::size_t max_input_faces = 20'000'000;
  // more vertices than this (used or not) -> kResourceExhausted
  std::size_t max_input_vertices = 60'000'000;
  // a larger file is rejected before it is read (the whole file is read into memory)
  std::uint64_t max_file_bytes = std::uint64_t{4} << 30;
};

}  // namespace sculpt::engine
