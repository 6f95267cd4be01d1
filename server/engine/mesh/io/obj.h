#pragma once
// Internal to engine/mesh/ (callers use mesh_io.h, which states the format's contract):
// the OBJ format (Wavefront), read and written.

#include <string>
#include <string_view>

#include "engine/errors.h"
#include "engine/mesh/io/mesh_sink.h"
#include "engine/mesh/mesh_limits.h"
#include "engine/mesh/trimesh.h"

namespace sculpt::engine::io {

// Reads OBJ `text` into `sink`; messages start with "path:line: ".
Status read_obj(std::string_view text, const std::string& path, MeshSink& sink);

// Appends `mesh` (compacted) as OBJ to `out`.
void write_obj(const TriMesh& mesh, std::string& out);

}  // namespace sculpt::engine::io
