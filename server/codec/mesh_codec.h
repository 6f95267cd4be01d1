#pragma once
// Mesh codec: a whole mesh <-> Draco bytes, for uploads (a client sends a Draco mesh to start
// a session from) and exports (the server sends the sculpted mesh back). Like the chunk codec
// (chunk_codec.h) this module depends on Draco only, never on the engine: it deals in flat
// arrays, and the engine validates what comes out (engine::build_mesh, mesh/mesh_io.h).
//
// What an upload keeps (decode_mesh):
// - every triangle with its orientation, and positions as Draco decodes them (dequantized to
//   float32 whatever quantization the sender used; unquantized positions are exact);
// - NOT the vertex or triangle order (edgebreaker renumbers both);
// - NOT other attributes: normals, texture coordinates, colours and generic attributes are
//   ignored. Draco makes one point per distinct combination of attribute values, so a
//   texture seam splits a vertex into several points; and edgebreaker splits a
//   non-manifold vertex into one point per fan. decode_mesh therefore welds points whose
//   decoded positions are bit-identical into one vertex: seams close again, and a
//   non-manifold upload stays non-manifold (engine::build_mesh then rejects it). Welding
//   can collapse a triangle whose corners quantized to one position; such triangles (a
//   repeated vertex) are dropped, as Draco's own encoder drops them: an edge collapse.
//
// What an export keeps (encode_mesh): every triangle with three distinct indices, with its
// orientation; positions within half a quantization step per axis, the step being the
// largest extent of the mesh's bounding box / (2^position_bits - 1); vertices no triangle
// uses are dropped by edgebreaker.
//
// Errors (as chunk_codec.h): false with a message in *error (when error is not null), the
// output arguments unchanged. Nothing throws: allocation failures inside Draco are caught
// and reported the same way. decode_mesh treats its bytes as untrusted input.

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace sculpt::codec {

// Draco speed of encode_mesh (0 smallest and slowest, 10 fastest): 5 is edgebreaker in the
// middle of the size/time trade-off, for an export encoded once.
inline constexpr int kMeshEncodeSpeed = 5;

// Decodes an uploaded Draco triangular mesh (bitstream 2.2, what Draco 1.5 encoders write;
// sequential or edgebreaker; without metadata).
// The caller bounds bytes.size() (the transport's message limit). On success replaces positions_xyz
// (xyz per vertex) and indices (3 per triangle, each < the vertex count, no triangle repeating a
// vertex) and returns true; points are welded by position as described at the top of this header,
// vertices in first-use order over the decoded triangles (deterministic).
// Returns false, outputs unchanged, for: empty input; no DRACO header; another bitstream
// version; a point cloud or another geometry type; header flags (metadata); a header that
// counts more than max_faces triangles or more than 3 * max_faces points (checked before
// Draco allocates anything); a Draco decode failure (truncated or corrupt data); no
// triangles (also after dropping collapsed ones); more than max_faces triangles decoded; no
// POSITION attribute, or one that is not float32 with 3 components; a non-finite position.
// Topology (manifold, orientation) is not checked here: pass the arrays to
// engine::build_mesh. Stateless: safe to call from several threads at once.
// Cost: Draco's decode plus one hash lookup per point.
bool decode_mesh(std::string_view bytes, std::vector<float>& positions_xyz,
                 std::vector<std::uint32_t>& indices, std::size_t max_faces, std::string* error);

// Encodes a mesh for export as one Draco triangular mesh: edgebreaker at kMeshEncodeSpeed,
// POSITION float32 quantized to position_bits on the mesh's own bounding box (Draco's
// default quantization), no other attribute. On success replaces `out` and returns true.
// Rejected, with `out` unchanged and a message in *error: position_bits outside [1, 30];
// positions_xyz.size() or indices.size() not a multiple of 3; no triangles; more than
// 2^32 - 1 vertices or triangles; an index >= the vertex count; a triangle repeating a
// vertex (edgebreaker would drop it silently); a non-finite position. Safe to call from
// several threads at once (each call builds its own encoder). Cost: Draco's encode.
bool encode_mesh(std::span<const float> positions_xyz, std::span<const std::uint32_t> indices,
                 int position_bits, std::string& out, std::string* error);

}  // namespace sculpt::codec
