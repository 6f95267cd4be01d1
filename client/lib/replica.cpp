#include "lib/replica.h"

#include <algorithm>
#include <array>
#include <cstring>
#include <set>
#include <utility>

namespace sculpt::client {
namespace {

std::string hex64(std::uint64_t v) {
  static const char* kDigits = "0123456789abcdef";
  std::string s(16, '0');
  for (int i = 15; i >= 0; --i, v >>= 4) s[static_cast<std::size_t>(i)] = kDigits[v & 15];
  return s;
}

void set_error(std::string* error, std::string message) {
  if (error) *error = std::move(message);
}

// Decodes one update into `out`; false with a message naming the chunk.
bool decode_update(const sculpt::v1::ChunkUpdate& update, ReplicaChunk& out, std::string* error) {
  std::string why;
  codec::DecodedChunk geometry;
  if (!codec::decode_chunk(update.draco(), geometry, &why)) {
    set_error(error, "chunk " + std::to_string(update.chunk_id()) + " version " +
                         std::to_string(update.version()) + ": " + why);
    return false;
  }
  out.version = update.version();
  out.checksum = codec::geometry_checksum(geometry);
  out.geometry = std::move(geometry);
  out.encoded_bytes = update.draco().size();
  return true;
}

}  // namespace

codec::QuantizationGrid to_codec_grid(const sculpt::v1::QuantizationGrid& grid) {
  codec::QuantizationGrid g;
  g.origin[0] = grid.origin().x();
  g.origin[1] = grid.origin().y();
  g.origin[2] = grid.origin().z();
  g.range = grid.range();
  // note: clamp before the narrowing cast so a hostile 2^32 - 1 does not wrap into range
  g.position_bits = static_cast<int>(std::min<std::uint32_t>(grid.position_bits(), 1000));
  g.normal_bits = static_cast<int>(std::min<std::uint32_t>(grid.normal_bits(), 1000));
  return g;
}

bool Replica::apply(const sculpt::v1::Snapshot& snapshot, std::string* error) {
  if (!codec::is_valid(to_codec_grid(snapshot.grid()))) {
    set_error(error, "snapshot at seq " + std::to_string(snapshot.seq()) +
                         ": invalid quantization grid (range " +
                         std::to_string(snapshot.grid().range()) + ", position_bits " +
                         std::to_string(snapshot.grid().position_bits()) + ", normal_bits " +
                         std::to_string(snapshot.grid().normal_bits()) + ")");
    return false;
  }
  // decode everything into a new map; the held one is untouched until all of it is good
  std::map<std::uint32_t, ReplicaChunk> chunks;
  for (const sculpt::v1::ChunkUpdate& update : snapshot.chunks()) {
    ReplicaChunk chunk;
    if (!decode_update(update, chunk, error)) return false;
    if (!chunks.emplace(update.chunk_id(), std::move(chunk)).second) {
      set_error(error, "snapshot at seq " + std::to_string(snapshot.seq()) + ": chunk " +
                           std::to_string(update.chunk_id()) + " given twice");
      return false;
    }
  }
  std::map<std::uint32_t, std::uint64_t> sums;
  for (const auto& [id, chunk] : chunks) sums.emplace_hint(sums.end(), id, chunk.checksum);
  const std::uint64_t sum = codec::replica_checksum(sums);
  if (sum != snapshot.mirror_checksum()) {
    set_error(error, "snapshot at seq " + std::to_string(snapshot.seq()) +
                         ": decoded chunks have replica checksum " + hex64(sum) +
                         ", the snapshot says " + hex64(snapshot.mirror_checksum()));
    return false;
  }
  chunks_ = std::move(chunks);
  grid_ = snapshot.grid();
  seq_ = snapshot.seq();
  has_snapshot_ = true;
  recount();
  return true;
}

bool Replica::apply(const sculpt::v1::Delta& delta, std::string* error) {
  const std::string where = "delta at seq " + std::to_string(delta.seq());
  if (!has_snapshot_) {
    set_error(error, where + ": no snapshot applied yet");
    return false;
  }
  if (delta.seq() < seq_) {
    set_error(error, where + ": seq goes backwards (replica is at " + std::to_string(seq_) + ")");
    return false;
  }
  std::set<std::uint32_t> removed(delta.removed_chunks().begin(), delta.removed_chunks().end());
  // decode every update first
  std::vector<std::pair<std::uint32_t, ReplicaChunk>> decoded;
  decoded.reserve(static_cast<std::size_t>(delta.updates_size()));
  std::set<std::uint32_t> updated;
  for (const sculpt::v1::ChunkUpdate& update : delta.updates()) {
    const std::uint32_t id = update.chunk_id();
    if (!updated.insert(id).second) {
      set_error(error, where + ": chunk " + std::to_string(id) + " updated twice");
      return false;
    }
    if (removed.count(id) != 0) {
      set_error(error, where + ": chunk " + std::to_string(id) + " both updated and removed");
      return false;
    }
    if (const auto held = chunks_.find(id);
        held != chunks_.end() && update.version() <= held->second.version) {
      set_error(error, where + ": stale chunk version: chunk " + std::to_string(id) + " version " +
                           std::to_string(update.version()) +
                           " is not newer than the held version " +
                           std::to_string(held->second.version));
      return false;
    }
    ReplicaChunk chunk;
    if (!decode_update(update, chunk, error)) {
      if (error) *error = where + ": " + *error;
      return false;
    }
    decoded.emplace_back(id, std::move(chunk));
  }
  // commit; the totals follow the chunks this delta touches, not the whole replica
  for (const std::uint32_t id : removed) {
    if (const auto held = chunks_.find(id); held != chunks_.end()) {
      count(held->second, -1);
      chunks_.erase(held);
    }
  }
  for (auto& [id, chunk] : decoded) {
    ReplicaChunk& slot = chunks_[id];
    count(slot, -1);  // nothing when new: an empty chunk counts zero
    slot = std::move(chunk);
    count(slot, +1);
  }
  seq_ = delta.seq();
  return true;
}

bool Replica::apply(const sculpt::v1::ServerMessage& message, std::string* error) {
  switch (message.message_case()) {
    case sculpt::v1::ServerMessage::kSnapshot:
      return apply(message.snapshot(), error);
    case sculpt::v1::ServerMessage::kDelta:
      return apply(message.delta(), error);
    default:
      return true;
  }
}

void Replica::clear() { *this = Replica(); }

std::uint64_t Replica::checksum() const {
  std::map<std::uint32_t, std::uint64_t> sums;
  for (const auto& [id, chunk] : chunks_) sums.emplace_hint(sums.end(), id, chunk.checksum);
  return codec::replica_checksum(sums);
}

const ReplicaChunk* Replica::find(std::uint32_t chunk_id) const {
  const auto it = chunks_.find(chunk_id);
  return it == chunks_.end() ? nullptr : &it->second;
}

void Replica::recount() {
  face_count_ = vertex_count_ = encoded_bytes_ = 0;
  for (const auto& [id, chunk] : chunks_) count(chunk, +1);
}

void Replica::count(const ReplicaChunk& chunk, int sign) {
  const auto add = [sign](std::size_t& total, std::size_t n) {
    if (sign > 0)
      total += n;
    else
      total -= n;
  };
  add(face_count_, chunk.geometry.indices.size() / 3);
  add(vertex_count_, chunk.geometry.positions.size() / 3);
  add(encoded_bytes_, chunk.encoded_bytes);
}

MeshArrays Replica::indexed_mesh() const {
  MeshArrays out;
  out.positions.reserve(3 * vertex_count_);
  out.normals.reserve(3 * vertex_count_);
  out.indices.reserve(3 * face_count_);
  for (const auto& [id, chunk] : chunks_) {
    const auto base = static_cast<std::uint32_t>(out.positions.size() / 3);
    const codec::DecodedChunk& g = chunk.geometry;
    out.positions.insert(out.positions.end(), g.positions.begin(), g.positions.end());
    out.normals.insert(out.normals.end(), g.normals.begin(), g.normals.end());
    for (const std::uint32_t i : g.indices) out.indices.push_back(base + i);
  }
  return out;
}

MeshArrays Replica::welded_mesh() const {
  MeshArrays out;
  // note: key on the float bit patterns: the session grid makes a shared vertex decode to
  // bit-identical floats in every chunk, and bits (unlike ==) keep -0 and 0 apart consistently
  std::map<std::array<std::uint32_t, 3>, std::uint32_t> point_by_bits;
  for (const auto& [id, chunk] : chunks_) {
    const codec::DecodedChunk& g = chunk.geometry;
    std::vector<std::uint32_t> remap(g.positions.size() / 3);
    for (std::size_t p = 0; p < remap.size(); ++p) {
      std::array<std::uint32_t, 3> key;
      std::memcpy(key.data(), &g.positions[3 * p], sizeof(key));
      const auto next = static_cast<std::uint32_t>(out.positions.size() / 3);
      const auto [it, inserted] = point_by_bits.emplace(key, next);
      if (inserted) {
        out.positions.insert(out.positions.end(), &g.positions[3 * p], &g.positions[3 * p] + 3);
        out.normals.insert(out.normals.end(), &g.normals[3 * p], &g.normals[3 * p] + 3);
      }
      remap[p] = it->second;
    }
    for (const std::uint32_t i : g.indices) out.indices.push_back(remap[i]);
  }
  return out;
}

std::vector<float> Replica::corner_positions() const {
  std::vector<float> out;
  out.reserve(9 * face_count_);
  for (const auto& [id, chunk] : chunks_) {
    const codec::DecodedChunk& g = chunk.geometry;
    for (const std::uint32_t i : g.indices) {
      out.insert(out.end(), &g.positions[3 * i], &g.positions[3 * i] + 3);
    }
  }
  return out;
}

}  // namespace sculpt::client
