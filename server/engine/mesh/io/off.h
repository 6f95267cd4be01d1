#pragma once
// Internal to engine/mesh/ (callers use mesh_io.h, which states the format's contract):
// the OFF format (ascii; COFF/NOFF/CNOFF read), read and written.

#include <string>
#include <string_view>

#include "engine/errors.h"
#include "engine/mesh/io/mesh_sink.h"
#include "engine/mesh/mesh_limits.h"
#include "engine/mesh/trimesh.h"

namespace sculpt::engine::io {

// Reads OFF `text` into `sink`, refusing declared counts above `limits` before reserving;
// messages start with "path:line: " (or "path: ").
Status read_off(std::string_view text, const std::string& path, const MeshLimits& limits,
                MeshSink& sink);

// Appends `mesh` (compacted) as OFF to `out`.
void write_off(const TriMesh& mesh, std::string& out);

}  // namespace sculpt::engine::io
