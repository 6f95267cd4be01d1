#pragma once
// ChunkCache: a session's chunks as its recipients hold them: the Draco bytes of every
// chunk on the session's QuantizationGrid, with its version and the seq that last changed
// it, the log of recent removals, and what a late joiner or a resume needs from them (a
// snapshot, or the changes after a seq). Chunk versions come from one counter: they only
// grow, even across chunk ids that are removed and reused.
//
// One flush's encoding: extract() copies a dirty chunk's geometry out of the mesh (on the
// strand), encode() runs Draco (on any thread, not the strand necessarily; it may split the
// work with an idle pool thread), commit() assigns versions in order (on the strand).
//
// Threading: the session's strand owns the cache. encode() may run on a pool thread while
// the strand goes on, as long as the strand meanwhile calls none of fit_grid(),
// reencode_all() and commit() (the session lands a flush before any of them).

#include <cstddef>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "codec/chunk_codec.h"
#include "codec/quantization.h"
#include "engine/mesh/adaptive_mesh.h"
#include "sculpt/v1/sculpt.pb.h"
#include "session/outbox.h"
#include "session/session_metrics.h"
#include "session/thread_pool.h"

namespace sculpt::session {

// One chunk of a flush: its geometry, then its encoded bytes.
struct EncodeJob {
  engine::ChunkId id = engine::kNoChunk;
  codec::ChunkData data;
  std::shared_ptr<const std::string> bytes;
  bool ok = false;  // encoded
  // codec::quantized_geometry_hash of `data`: equal to the cached chunk's, the encode would
  // give the recipients what they hold already
  std::uint64_t quantized_hash = 0;
};

class ChunkCache {
 public:
  // `session_id` names the session in log lines; `metrics` may be null.
  ChunkCache(std::string session_id, ThreadPool& pool, int position_bits, int normal_bits,
             int encode_speed, SessionMetrics* metrics);

  const codec::QuantizationGrid& grid() const { return grid_; }
  // A new grid: a cube twice the mesh's bounds. Takes effect at the next reencode_all().
  void fit_grid(const engine::AdaptiveMesh& mesh);

  // Copies chunk `id`'s geometry out of `mesh` into `job`. False when the chunk has no
  // faces (for a recipient it is gone), or, with *outside_grid set, when a vertex lies
  // outside the grid (the session needs a new one).
  bool extract(engine::AdaptiveMesh& mesh, engine::ChunkId id, EncodeJob& job,
               bool* outside_grid) const;
  // True when the cache holds `job`'s chunk with the same quantized geometry (the hash
  // extract() computed): its encode would decode to the triangles the recipients hold, so
  // the flush leaves it out (no encode, no version, nothing sent).
  bool unchanged(const EncodeJob& job) const;
  // Encodes every job (ok false and a log line for one that fails). `heavy`: a share handed
  // to another pool thread goes to the pool's heavy lane (see is_heavy()).
  void encode(std::vector<EncodeJob>& jobs, bool heavy = false);
  // True when encoding `jobs` is heavy work (more than kHeavyEncodeFaces triangles, 3 to 6
  // ms of Draco): it then never takes the pool's last thread (session/thread_pool.h), so
  // that a session whose every dab changes most of a big mesh cannot fill the pool with its
  // encodes.
  static bool is_heavy(const std::vector<EncodeJob>& jobs);
  static constexpr std::size_t kHeavyEncodeFaces = 20'000;
  // A landed flush at `seq`: each encoded job's chunk takes the next version, each id of
  // `removed` that the cache holds leaves it (and enters the removal log). Fills what the
  // recipients' Delta carries.
  void commit(const std::vector<EncodeJob>& jobs, const std::vector<engine::ChunkId>& removed,
              std::uint64_t seq, std::vector<EncodedChunk>* updates,
              std::vector<std::uint32_t>* removed_ids);
  // A new encoder on the current grid, and every live chunk of `mesh` encoded again at
  // `seq`; the removal log restarts, and a resume from `seq` or older gets a snapshot (the
  // chunk ids may have been renumbered). Leaves the mesh's dirty set as it is.
  void reencode_all(engine::AdaptiveMesh& mesh, std::uint64_t seq);

  // The changes after `after_seq` up to `published_seq`, when the cache can still tell:
  // after the newest renumbering and within the removal log. False: send a snapshot.
  bool changes_since(std::uint64_t after_seq, std::uint64_t published_seq,
                     std::vector<EncodedChunk>* updates, std::vector<std::uint32_t>* removed) const;
  // Every chunk, the grid and the replica checksum, as of `seq`.
  std::shared_ptr<const v1::Snapshot> snapshot(std::uint64_t seq);
  // codec::replica_checksum of the chunks as a recipient decodes them (cached per chunk).
  std::uint64_t replica_checksum();
  // The encoded bytes the cache holds (the memory budget's estimate counts them).
  std::size_t bytes() const { return bytes_; }

 private:
  struct ChunkState {
    std::uint64_t version = 0;
    std::shared_ptr<const std::string> draco;
    std::uint64_t changed_seq = 0;
    std::optional<std::uint64_t> checksum;  // of the decoded bytes, computed on demand
    std::uint64_t quantized_hash = 0;       // of the geometry `draco` encodes
  };

  void encode_range(EncodeJob* begin, EncodeJob* end, codec::ChunkEncoder& encoder) const;
  void commit(const EncodeJob& job, std::uint64_t seq, ChunkState& state);

  const std::string session_id_;
  ThreadPool& pool_;
  const int position_bits_;
  const int normal_bits_;
  const int encode_speed_;
  SessionMetrics* const metrics_;  // may be null

  codec::QuantizationGrid grid_;
  std::optional<codec::ChunkEncoder> encoder_;
  std::map<engine::ChunkId, ChunkState> chunks_;
  std::deque<std::pair<std::uint64_t, engine::ChunkId>> removals_;  // (seq, id), bounded
  std::uint64_t resume_floor_ = 0;  // a resume from this seq or older gets a snapshot
  std::uint64_t version_counter_ = 0;
  std::size_t bytes_ = 0;  // sum of the chunks' encoded sizes
};

}  // namespace sculpt::session
