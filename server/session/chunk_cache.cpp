#include "session/chunk_cache.h"

#include <algorithm>
#include <utility>

#include "telemetry/log.h"

namespace sculpt::session {
namespace {

using telemetry::Level;
using telemetry::log;

constexpr std::size_t kMaxRemovalsKept = 4096;  // older removals: a resume gets a snapshot

}  // namespace

ChunkCache::ChunkCache(std::string session_id, ThreadPool& pool, int position_bits, int normal_bits,
                       int encode_speed, SessionMetrics* metrics)
    : session_id_(std::move(session_id)),
      pool_(pool),
      position_bits_(position_bits),
      normal_bits_(normal_bits),
      encode_speed_(encode_speed),
      metrics_(metrics) {}

void ChunkCache::fit_grid(const engine::AdaptiveMesh& mesh) {
  const engine::Aabb box = mesh.chunks().bounds();
  const float lo[3] = {box.min[0], box.min[1], box.min[2]};
  const float hi[3] = {box.max[0], box.max[1], box.max[2]};
  grid_ = codec::grid_for_bounds(lo, hi, 2.0f, 1e-3f, position_bits_, normal_bits_);
}

bool ChunkCache::extract(engine::AdaptiveMesh& mesh, engine::ChunkId id, EncodeJob& job,
                         bool* outside_grid) const {
  engine::ChunkGeometry g;
  mesh.chunk_geometry(id, g);
  if (g.indices.empty()) return false;
  for (std::size_t i = 0; i < g.positions.size(); i += 3) {
    if (!codec::contains(grid_, g.positions[i], g.positions[i + 1], g.positions[i + 2])) {
      *outside_grid = true;
      return false;
    }
  }
  job.id = id;
  job.data.chunk_id = static_cast<std::uint32_t>(id);
  job.data.positions = std::move(g.positions);
  job.data.normals = std::move(g.normals);
  job.data.indices = std::move(g.indices);
  job.quantized_hash = codec::quantized_geometry_hash(job.data, grid_);
  return true;
}

bool ChunkCache::unchanged(const EncodeJob& job) const {
  const auto it = chunks_.find(job.id);
  return it != chunks_.end() && it->second.draco && it->second.quantized_hash == job.quantized_hash;
}

void ChunkCache::encode_range(EncodeJob* begin, EncodeJob* end,
                              codec::ChunkEncoder& encoder) const {
  for (EncodeJob* job = begin; job != end; ++job) {
    auto bytes = std::make_shared<std::string>();
    std::string error;
    const auto t0 = Clock::now();
    job->ok = encoder.encode(job->data, *bytes, &error);
    if (!job->ok) {
      log(Level::kError, "chunk encode failed",
          {{"session", session_id_}, {"chunk", job->id}, {"error", error}});
      continue;
    }
    if (metrics_) {
      metrics_->chunk_encode_seconds.observe(seconds_since(t0));
      metrics_->chunks_encoded.inc();
      metrics_->chunk_bytes_encoded.add(static_cast<std::uint64_t>(bytes->size()));
    }
    job->bytes = std::move(bytes);
  }
}

// Encodes the flush's chunks in two halves: one here, one on another pool thread, so one
// flush's encoding is not bound to one core; if no pool thread has picked the first half
// up by the time this one is done, this thread does it too (ClaimableTask). When no thread
// is idle the other cores are busy with other sessions: the split would only add a
// hand-off, so it all runs here.
bool ChunkCache::is_heavy(const std::vector<EncodeJob>& jobs) {
  std::size_t faces = 0;
  for (const EncodeJob& job : jobs) faces += job.data.indices.size() / 3;
  return faces > kHeavyEncodeFaces;
}

void ChunkCache::encode(std::vector<EncodeJob>& jobs, bool heavy) {
  const std::size_t n = jobs.size();
  if (n < 2 || !pool_.has_idle_thread()) {
    encode_range(jobs.data(), jobs.data() + n, *encoder_);
    return;
  }
  EncodeJob* const begin = jobs.data();
  EncodeJob* const mid = jobs.data() + n / 2;
  const auto first_half = ClaimableTask::post_urgent(
      pool_,
      [this, begin, mid] {
        codec::ChunkEncoder encoder(grid_, codec::EncodeOptions{encode_speed_});
        encode_range(begin, mid, encoder);
      },
      heavy);
  encode_range(mid, jobs.data() + n, *encoder_);
  first_half->run_or_wait();
}

void ChunkCache::commit(const EncodeJob& job, std::uint64_t seq, ChunkState& state) {
  if (state.draco) bytes_ -= state.draco->size();
  bytes_ += job.bytes->size();
  state.version = ++version_counter_;
  state.draco = job.bytes;
  state.changed_seq = seq;
  state.checksum.reset();
  state.quantized_hash = job.quantized_hash;
}

void ChunkCache::commit(const std::vector<EncodeJob>& jobs,
                        const std::vector<engine::ChunkId>& removed, std::uint64_t seq,
                        std::vector<EncodedChunk>* updates,
                        std::vector<std::uint32_t>* removed_ids) {
  for (const EncodeJob& job : jobs) {
    if (!job.ok) continue;
    ChunkState& state = chunks_[job.id];
    commit(job, seq, state);
    updates->push_back({static_cast<std::uint32_t>(job.id), state.version, state.draco});
  }
  for (const engine::ChunkId id : removed) {
    if (const auto it = chunks_.find(id); it != chunks_.end() && it->second.draco)
      bytes_ -= it->second.draco->size();
    if (chunks_.erase(id)) {
      removed_ids->push_back(static_cast<std::uint32_t>(id));
      removals_.emplace_back(seq, id);
    }
  }
  while (removals_.size() > kMaxRemovalsKept) {
    resume_floor_ = std::max(resume_floor_, removals_.front().first);
    removals_.pop_front();
  }
}

void ChunkCache::reencode_all(engine::AdaptiveMesh& mesh, std::uint64_t seq) {
  encoder_.emplace(grid_, codec::EncodeOptions{encode_speed_});
  chunks_.clear();
  bytes_ = 0;
  removals_.clear();
  const engine::ChunkIndex& index = mesh.chunks();
  std::vector<EncodeJob> jobs;
  for (std::size_t i = 0; i < index.id_count(); ++i) {
    const auto id = static_cast<engine::ChunkId>(i);
    if (!index.is_alive(id)) continue;
    bool outside = false;
    if (extract(mesh, id, jobs.emplace_back(), &outside)) continue;
    jobs.pop_back();
    // note: cannot happen with a grid made for these bounds
    if (outside)
      log(Level::kError, "chunk outside a fresh grid", {{"session", session_id_}, {"chunk", id}});
  }
  encode(jobs);
  for (const EncodeJob& job : jobs)
    if (job.ok) commit(job, seq, chunks_[job.id]);
  resume_floor_ = seq;
}

bool ChunkCache::changes_since(std::uint64_t after_seq, std::uint64_t published_seq,
                               std::vector<EncodedChunk>* updates,
                               std::vector<std::uint32_t>* removed) const {
  // note: strictly after the floor: a replica at the floor's very seq may hold the chunks
  // from before the re-grid, checkpoint or restart that renumbered them
  if (after_seq <= resume_floor_ || after_seq > published_seq) return false;
  for (const auto& [id, c] : chunks_)
    if (c.changed_seq > after_seq)
      updates->push_back({static_cast<std::uint32_t>(id), c.version, c.draco});
  for (const auto& [seq, id] : removals_)
    if (seq > after_seq && !chunks_.count(id)) removed->push_back(static_cast<std::uint32_t>(id));
  return true;
}

std::uint64_t ChunkCache::replica_checksum() {
  std::map<std::uint32_t, std::uint64_t> sums;
  for (auto& [id, c] : chunks_) {
    if (!c.checksum) {
      codec::DecodedChunk decoded;
      std::string error;
      if (!codec::decode_chunk(*c.draco, decoded, &error)) {
        log(Level::kError, "own chunk does not decode",
            {{"session", session_id_}, {"error", error}});
        c.checksum = 0;
      } else {
        c.checksum = codec::geometry_checksum(decoded);
      }
    }
    sums[static_cast<std::uint32_t>(id)] = *c.checksum;
  }
  return codec::replica_checksum(sums);
}

std::shared_ptr<const v1::Snapshot> ChunkCache::snapshot(std::uint64_t seq) {
  auto snapshot = std::make_shared<v1::Snapshot>();
  snapshot->set_seq(seq);
  v1::QuantizationGrid* g = snapshot->mutable_grid();
  g->mutable_origin()->set_x(grid_.origin[0]);
  g->mutable_origin()->set_y(grid_.origin[1]);
  g->mutable_origin()->set_z(grid_.origin[2]);
  g->set_range(grid_.range);
  g->set_position_bits(static_cast<std::uint32_t>(grid_.position_bits));
  g->set_normal_bits(static_cast<std::uint32_t>(grid_.normal_bits));
  for (const auto& [id, c] : chunks_) {
    v1::ChunkUpdate* u = snapshot->add_chunks();
    u->set_chunk_id(static_cast<std::uint32_t>(id));
    u->set_version(c.version);
    u->set_draco(*c.draco);
  }
  snapshot->set_mirror_checksum(replica_checksum());
  return snapshot;
}

}  // namespace sculpt::session
