#pragma once
// glTF 2.0 binary (.glb) export of a whole mesh, the format three.js and Blender import
// natively (the page's "download .glb", GET /api/export?format=glb, docs/server.md). Like
// mesh_codec.h it deals in flat arrays and never sees the engine; it depends on nothing.
//
// What the file holds: one scene with one node and one mesh of one indexed triangle
// primitive (mode 4): POSITION (float32 VEC3, with the min/max the spec requires), NORMAL
// (float32 VEC3, unit length: the area-weighted average of the adjacent triangles' normals,
// (0, 0, 1) at a vertex whose triangles all have zero area) and the indices (uint32
// SCALAR), in one buffer, little-endian. Vertices and triangles keep their order, so a
// reader that keeps them (three.js's GLTFLoader does) sees the exporter's mesh exactly:
// positions bit-identical, the same welded vertices, counter-clockwise triangles.
//
// Uploads of .glb are not read here: the page converts them (docs/web.md, "Files").

#include <cstdint>
#include <span>
#include <string>
#include <string_view>

namespace sculpt::codec {

// Writes positions_xyz (xyz per vertex) and indices (3 per triangle) as one .glb, the
// node named `name` (JSON-escaped here; may be empty). On success replaces `out` and
// returns true. Rejected, with `out` unchanged and a message in *error (when not null):
// positions_xyz.size() or indices.size() not a multiple of 3; no triangles; an index >= the
// vertex count; a non-finite position; a file that would exceed 4 GiB (a .glb's length is
// 32-bit). Thread-safe. Cost: linear; the file is about 24 bytes per vertex plus 12 per
// triangle.
bool encode_glb(std::span<const float> positions_xyz, std::span<const std::uint32_t> indices,
                std::string_view name, std::string& out, std::string* error);

}  // namespace sculpt::codec
