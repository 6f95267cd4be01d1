#pragma once
// Internal to engine/mesh/ (callers use mesh_io.h, which states the format's contract):
// the PLY format (ascii and both binary byte orders read; binary little-endian
// written).

#include <string>
#include <string_view>

#include "engine/errors.h"
#include "engine/mesh/io/mesh_sink.h"
#include "engine/mesh/mesh_limits.h"
#include "engine/mesh/trimesh.h"

namespace sculpt::engine::io {

// Reads PLY `text` into `sink`, refusing declared counts above `limits` before reserving;
// messages start with "path: " and give the line (ascii) or the element number.
Status read_ply(std::string_view text, const std::string& path, const MeshLimits& limits,
                MeshSink& sink);

// Appends `mesh` (compacted) as binary little-endian PLY to `out`.
void write_ply(const TriMesh& mesh, std::string& out);

}  // namespace sculpt::engine::io
