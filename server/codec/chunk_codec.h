#pragma once
// Chunk codec: one dirty chunk <-> one Draco mesh (docs/server.md, "Flushes", "Chunks on one
// grid").
//
// The server encodes every dirty chunk on the session's QuantizationGrid; clients (the C++
// client library and, through draco3d, the browser) decode. This module depends on Draco
// only, never on the engine: the client reuses decode_chunk without linking the engine.
//
// What survives a round trip (Draco 1.5.5, bitstream 2.2):
// - every triangle, with its orientation; positions within max_position_error(grid) of the
//   input (POSITION uses the grid's explicit quantization, so a vertex shared by two chunks
//   decodes to bit-identical floats in both); normals within the octahedral quantization of
//   normal_bits (worst measured 3.7e-3 at 10 bits over all directions,
//   about two octahedral grid spacings 2 / (2^bits - 2); decoded normals are unit length).
// - NOT the vertex order nor the triangle order: edgebreaker (speeds 0-9) renumbers both.
//   Compare decoded chunks with geometry_checksum, never by index.
// - NOT necessarily the point count: edgebreaker drops vertices no triangle uses and splits
//   non-manifold vertices (two fans meeting at one vertex, which happens on chunk borders)
//   into one point per fan, each with the same decoded position and normal.
// - chunk_id and version are not in the Draco bytes: they travel beside them in the Delta.
//
// Errors (STYLE.md, "Errors in three layers"): codec calls return false with a message in
// *error (when error is not null) and leave their output argument unchanged. Nothing throws:
// allocation failures inside Draco are caught and reported the same way. decode_chunk
// treats its bytes as untrusted input from the network.

#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "codec/quantization.h"

namespace sculpt::codec {

// Size limits, the same for encode and decode (so a chunk the server could encode always
// decodes). Engine chunks split once they pass 512 faces (ChunkOptions::max_faces_per_chunk,
// engine/mesh/adaptive_mesh.h), so these leave 2000x headroom while bounding what a hostile
// 30-byte header can make the decoder allocate (Draco sizes its tables from the counts in
// the header) to tens of MB.
inline constexpr std::size_t kMaxChunkPoints = std::size_t{1} << 20;
inline constexpr std::size_t kMaxChunkFaces = std::size_t{1} << 20;
inline constexpr std::size_t kMaxEncodedChunkBytes = std::size_t{1} << 26;  // 64 MiB

// One chunk's geometry as the server hands it to the codec.
struct ChunkData {
  std::uint32_t chunk_id = 0;          // not encoded (see the top of this header)
  std::uint64_t version = 0;           // not encoded
  std::vector<float> positions;        // xyz per vertex, world units, inside the grid
  std::vector<float> normals;          // xyz per vertex, unit length (zero encodes as +x)
  std::vector<std::uint32_t> indices;  // 3 per triangle, counter-clockwise, into the vertices
};

struct EncodeOptions {
  // Draco speed, 0 (smallest, slowest) to 10 (fastest). 0-9 select edgebreaker, 10 the
  // sequential coder (keeps vertex order, about 3.7x bigger). 7 is the measured default for
  // live deltas: 10-16x smaller than raw, 0.15-0.3 us per triangle to encode
  // (bench/codec_bench.cpp).
  int speed = 7;
};

// A decoded chunk: point arrays and triangles as Draco returns them (order not preserved).
struct DecodedChunk {
  std::vector<float> positions;        // xyz per point
  std::vector<float> normals;          // xyz per point, unit length up to quantization
  std::vector<std::uint32_t> indices;  // 3 per triangle, each < positions.size() / 3
};

// Encodes chunks on one grid with one Draco encoder configuration, built once; the session
// keeps one per strand. Not thread-safe (one encoder per thread). Each encode builds one
// draco::Mesh (two attribute buffers and the face array); the rest is Draco's own work.
class ChunkEncoder {
 public:
  explicit ChunkEncoder(const QuantizationGrid& grid, const EncodeOptions& options = {});
  ~ChunkEncoder();
  ChunkEncoder(ChunkEncoder&&) noexcept;
  ChunkEncoder& operator=(ChunkEncoder&&) noexcept;
  ChunkEncoder(const ChunkEncoder&) = delete;
  ChunkEncoder& operator=(const ChunkEncoder&) = delete;

  // Encodes `chunk` as one Draco triangular mesh: POSITION float32 quantized on the grid,
  // NORMAL float32 with normal_bits. On success replaces out_bytes and returns true.
  // Rejected, with out_bytes unchanged and a message in *error:
  // - an invalid grid or speed outside [0, 10];
  // - no triangles; positions.size() not a multiple of 3; normals.size() != positions.size();
  //   indices.size() not a multiple of 3; more than kMaxChunkPoints points or kMaxChunkFaces
  //   triangles; an index >= the vertex count;
  // - a triangle with a repeated index (a == b, b == c or a == c): edgebreaker drops such
  //   triangles silently, so the face count would change. Triangles with three distinct
  //   indices are kept even when their positions coincide (zero area);
  // - any non-finite position or normal component;
  // - any position outside the grid (contains() false): the caller must re-grid.
  bool encode(const ChunkData& chunk, std::string& out_bytes, std::string* error);

  const QuantizationGrid& grid() const { return grid_; }
  const EncodeOptions& options() const { return options_; }

 private:
  struct Impl;
  QuantizationGrid grid_;
  EncodeOptions options_;
  std::unique_ptr<Impl> impl_;  // the configured draco::Encoder
};

// A 64-bit hash of what ChunkEncoder::encode hands Draco's coder for `chunk` on `grid`: the
// triangles' indices, each vertex's position as Draco quantizes it on the grid and its
// normal in Draco's octahedral coordinates of grid.normal_bits (Draco's own quantizer and
// transform, so the integers are the ones it would code). Draco's output is a function of
// those integers alone, so two chunks with equal hashes decode to the same triangles (up to
// 2^-64 collisions): the server skips re-encoding a dirty chunk whose hash equals that of its
// last encode (a relaxation or a normal change below one quantization step). The hash
// depends on the vertex and triangle order, so a reordered but equal chunk hashes
// differently (it is then encoded: never wrong, only not skipped). O(vertices + triangles),
// no allocation. Precondition: is_valid(grid) and normals.size() == positions.size().
std::uint64_t quantized_geometry_hash(const ChunkData& chunk, const QuantizationGrid& grid);

// One-shot form of ChunkEncoder(grid, options).encode(chunk, out_bytes, error); builds the
// encoder configuration for this call only (a few small option maps).
bool encode_chunk(const ChunkData& chunk, const QuantizationGrid& grid,
                  const EncodeOptions& options, std::string& out_bytes, std::string* error);

// Decodes one chunk from untrusted bytes. On success replaces `out` and returns true. Returns
// false, with `out` unchanged and a message in *error, for anything that is not a chunk this
// codec writes: empty, truncated or over kMaxEncodedChunkBytes input; a header that is not
// Draco bitstream 2.2 of a triangular mesh (sequential or edgebreaker) without metadata;
// a header or a decoded mesh that counts more than kMaxChunkPoints points or kMaxChunkFaces
// faces (checked before Draco allocates); no triangles; a missing or malformed POSITION or
// NORMAL attribute (float32, 3 components); an index out of range; a non-finite value.
// Stateless: safe to call from several threads at once.
bool decode_chunk(std::string_view bytes, DecodedChunk& out, std::string* error);

// A 64-bit checksum of a decoded chunk's triangles that does not depend on vertex order,
// triangle order or which corner a triangle starts at, but does on orientation.
// Each triangle is three corners of six 32-bit words (the bit patterns of the position and
// normal floats). It is rotated to its lexicographically smallest rotation (orientation
// kept) and hashed to 64 bits (FNV-1a over 64-bit words, then the splitmix64 finalizer);
// the chunk checksum mixes the sum mod 2^64 of the triangle hashes with the triangle count.
// O(triangles), no allocation; the same value on every platform (it hashes values, not
// memory). Point count is not hashed (see "NOT necessarily the point count" above). Any
// change of a decoded bit changes its triangle's hash, so a vertex moved by more than one
// quantization step changes the checksum (up to 2^-64 collisions; this is a consistency
// check, not a defence against crafted collisions). The server hashes its own
// encoded-then-decoded chunks, the client its decoded replica: equal when the replica holds
// the server's bytes. Triangles with an index out of range are skipped (decode_chunk never
// returns one).
std::uint64_t geometry_checksum(const DecodedChunk& chunk);

// A checksum of a whole replica from each chunk's geometry_checksum: FNV-1a over 64-bit
// words, (chunk id, checksum) per chunk in increasing chunk id order (a std::map iterates
// in that order), then mixed with the chunk count.
std::uint64_t replica_checksum(const std::map<std::uint32_t, std::uint64_t>& checksum_by_chunk);
// The same, hashing each chunk first: equal to the overload above fed geometry_checksum.
std::uint64_t replica_checksum(const std::map<std::uint32_t, DecodedChunk>& chunks);

}  // namespace sculpt::codec
