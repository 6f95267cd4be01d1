#pragma once
// The client's copy of a session's mesh (docs/server.md, "Chunks on one grid"): chunk id ->
// version, decoded geometry and that geometry's checksum, built from the Snapshot a joiner
// receives and kept current by the Deltas that follow.
//
// Every chunk is decoded with the codec's decode_chunk (the client never links the engine),
// so the replica holds exactly the triangles the server encoded; its checksum() is the
// codec's replica_checksum over the held chunks and equals Snapshot.mirror_checksum and
// GetSession's replica_checksum for the same seq.
//
// Errors (STYLE.md, "Errors in three layers"): apply() treats every message as untrusted
// input. It decodes and checks everything first and commits only when all of it is good:
// on error it returns false with a message in *error (when not null) and the replica is
// unchanged. Nothing throws except std::bad_alloc.
//
// Not thread-safe: one thread applies messages (the one that reads the stream's queue).

#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "codec/chunk_codec.h"
#include "codec/quantization.h"
#include "sculpt/v1/sculpt.pb.h"

namespace sculpt::client {

// One held chunk.
struct ReplicaChunk {
  std::uint64_t version = 0;  // ChunkUpdate.version of the bytes it was decoded from
  codec::DecodedChunk
      geometry;                // as decode_chunk returned it (point and triangle order are Draco's)
  std::uint64_t checksum = 0;  // codec::geometry_checksum(geometry)
  std::size_t encoded_bytes = 0;  // size of the Draco bytes (for statistics)
};

// The replica's triangles as flat arrays, e.g. for writing a PLY or OBJ file.
struct MeshArrays {
  std::vector<float> positions;        // xyz per point
  std::vector<float> normals;          // xyz per point, unit length up to quantization
  std::vector<std::uint32_t> indices;  // 3 per triangle, counter-clockwise, into the points
};

// The proto grid as the codec's struct (bits are copied as given; check codec::is_valid).
codec::QuantizationGrid to_codec_grid(const sculpt::v1::QuantizationGrid& grid);

class Replica {
 public:
  // Replaces everything with the snapshot: its grid, seq and chunks. Rejected (replica
  // unchanged): an invalid grid (codec::is_valid false), a chunk id given twice, any chunk
  // whose bytes do not decode, or a checksum of the decoded chunks different from
  // snapshot.replica_checksum (the message names both values). A snapshot may be older than
  // the held seq (the server re-grids or resumes from a checkpoint): it replaces the replica.
  bool apply(const sculpt::v1::Snapshot& snapshot, std::string* error);

  // Applies one delta: each update replaces (or adds) its chunk, each removed chunk is erased.
  // Rejected (replica unchanged): no snapshot applied yet; delta.seq below seq(); a chunk id
  // given twice in updates, or both updated and removed; an update whose version is not newer
  // than the held one ("stale chunk version": coalescing only ever sends newer versions);
  // bytes that do not decode. A removed chunk the replica does not hold is ignored (a chunk
  // created and removed while the updates were coalesced may be reported removed only).
  // A delta without updates (seq only) is valid and advances seq.
  bool apply(const sculpt::v1::Delta& delta, std::string* error);

  // Applies the snapshot or delta a ServerMessage carries; any other message (Ack, Presence,
  // EventError, Joined) is not about the mesh and returns true without a change.
  bool apply(const sculpt::v1::ServerMessage& message, std::string* error);

  // Forgets everything (back to the default-constructed state).
  void clear();

  // True once a snapshot was applied.
  bool has_snapshot() const { return has_snapshot_; }
  // The newest event seq the replica reflects (0 before the first snapshot).
  std::uint64_t seq() const { return seq_; }
  // The grid of the last snapshot (defaults before the first).
  const sculpt::v1::QuantizationGrid& grid() const { return grid_; }

  std::size_t chunk_count() const { return chunks_.size(); }
  // Triangles over all chunks; every face of the server's mesh is in exactly one chunk.
  std::size_t face_count() const { return face_count_; }
  // Decoded points over all chunks: points on chunk borders count once per chunk, and the
  // decoder may split a non-manifold vertex (chunk_codec.h), so this is not the mesh's vertex
  // count.
  std::size_t vertex_count() const { return vertex_count_; }
  // Sum of the held chunks' Draco sizes in bytes.
  std::size_t encoded_bytes() const { return encoded_bytes_; }

  // codec::replica_checksum over the held chunks' geometry checksums (O(chunks)).
  std::uint64_t checksum() const;

  // Every held chunk in increasing id order.
  const std::map<std::uint32_t, ReplicaChunk>& chunks() const { return chunks_; }
  // The chunk with this id, or null.
  const ReplicaChunk* find(std::uint32_t chunk_id) const;

  // All chunks concatenated in increasing id order, indices offset per chunk (points on chunk
  // borders appear once per chunk; O(points + triangles)).
  MeshArrays indexed_mesh() const;
  // The same triangles with points of bit-identical position merged, so the mesh is connected
  // across chunk borders (the session grid makes a shared vertex decode identically in every
  // chunk); normals of the first occurrence are kept. O((points + triangles) log points).
  MeshArrays welded_mesh() const;
  // Three corners of nine floats (xyz) per triangle, in the order of indexed_mesh().
  std::vector<float> corner_positions() const;

 private:
  void recount();
  void count(const ReplicaChunk& chunk, int sign);  // adds (+1) or removes (-1) its totals

  bool has_snapshot_ = false;
  std::uint64_t seq_ = 0;
  sculpt::v1::QuantizationGrid grid_;
  std::map<std::uint32_t, ReplicaChunk> chunks_;
  std::size_t face_count_ = 0;
  std::size_t vertex_count_ = 0;
  std::size_t encoded_bytes_ = 0;
};

}  // namespace sculpt::client
