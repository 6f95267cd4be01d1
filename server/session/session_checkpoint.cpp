#include <algorithm>
#include <cstdint>
#include <span>
#include <string_view>

#include "engine/mesh/mesh_io.h"
#include "session/session.h"
#include "telemetry/log.h"

namespace sculpt::session {
namespace {

using telemetry::Level;
using telemetry::log;

std::int64_t now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

constexpr const char* kBaseKind = "mesh";  // the base is stored as exact mesh bytes

engine::SculptorOptions sculptor_options(const SessionOptions& o) {
  engine::SculptorOptions s;
  s.max_mesh_faces = o.max_session_faces;
  return s;
}

// The mesh a session continues on: rebuilt from the bytes it stored, so that a restart
// from those bytes gives the same AdaptiveMesh, handle for handle.
engine::Status mesh_from_bytes(std::string_view bytes, std::size_t max_faces,
                               std::optional<engine::Sculptor>& out, const SessionOptions& o) {
  engine::TriMesh mesh;
  engine::MeshLimits limits;
  limits.max_input_faces = std::max<std::size_t>(max_faces, 1);
  if (engine::Status s = engine::decode_mesh_bytes(bytes, mesh, limits); !s) return s;
  out.emplace(engine::AdaptiveMesh(std::move(mesh)), sculptor_options(o));
  return engine::Status::ok();
}

}  // namespace

engine::Status Session::from_store(const store::Status& s) {
  switch (s.code()) {
    case store::StoreCode::kOk:
      return engine::Status::ok();
    case store::StoreCode::kInvalidArgument:
      return engine::invalid_argument(s.message());
    case store::StoreCode::kNotFound:
      return engine::not_found(s.message());
    case store::StoreCode::kResourceExhausted:
      return engine::resource_exhausted(s.message());
    case store::StoreCode::kNotOwner:  // another replica serves it: the client retries
    case store::StoreCode::kUnavailable:
      return engine::unavailable(s.message());
    case store::StoreCode::kAlreadyExists:
    case store::StoreCode::kFailedPrecondition:
    case store::StoreCode::kInternal:
      break;
  }
  return engine::internal_error(s.message());
}

engine::Status Session::create(const std::string& id, const std::string& name, engine::TriMesh base,
                               const store::KeyHashes& keys, store::SessionStore& store,
                               ThreadPool& pool, const SessionOptions& options,
                               SessionMetrics* metrics, std::shared_ptr<Session>* out) {
  const std::string bytes = engine::encode_mesh_bytes(base);
  if (store::Status s = store.create_session(id, name, kBaseKind, bytes, keys); !s)
    return from_store(s);
  std::shared_ptr<Session> session(
      new Session(id, name, now_ms(), keys, store, pool, options, metrics, /*lease_epoch=*/0));
  if (engine::Status s = session->load_from_store(); !s) {
    store.delete_session(id);
    return s;
  }
  *out = std::move(session);
  return engine::Status::ok();
}

engine::Status Session::restore(const std::string& id, store::SessionStore& store, ThreadPool& pool,
                                const SessionOptions& options, SessionMetrics* metrics,
                                std::shared_ptr<Session>* out, std::int64_t lease_epoch,
                                bool from_base) {
  store::StoredSession stored;
  if (store::Status s = store.load_session(id, &stored); !s) return from_store(s);
  std::shared_ptr<Session> session(new Session(id, stored.info.name, stored.info.created_at_ms,
                                               stored.keys, store, pool, options, metrics,
                                               lease_epoch));
  if (engine::Status s = session->load_from_store(from_base); !s) return s;
  *out = std::move(session);
  return engine::Status::ok();
}

// Newest loadable checkpoint (else the base), then the log after it, then the ends of the
// strokes the log leaves open. Runs before the session is shared, or on its strand.
engine::Status Session::load_from_store(bool from_base) {
  const auto started = Clock::now();
  store::StoredSession stored;
  if (store::Status s = store_.load_session(id_, &stored); !s) return from_store(s);
  if (stored.base_kind != kBaseKind)
    return engine::internal_error("session " + id_ + " has an unknown base kind '" +
                                  stored.base_kind + "'");
  std::uint64_t from_seq = 0;
  std::optional<engine::Sculptor> sculptor;
  std::int64_t max_seq = INT64_MAX;
  for (int attempt = 0; attempt < store::kCheckpointsKept && !sculptor && !from_base; ++attempt) {
    std::optional<store::Checkpoint> snap;
    if (store::Status s = store_.latest_checkpoint(id_, &snap, max_seq); !s) return from_store(s);
    if (!snap) break;
    if (engine::Status s = mesh_from_bytes(snap->payload, SIZE_MAX, sculptor, options_); !s) {
      log(Level::kWarn, "checkpoint unreadable, trying an older one",
          {{"session", id_}, {"seq", snap->seq}, {"error", s.message()}});
      max_seq = snap->seq - 1;
      continue;
    }
    from_seq = static_cast<std::uint64_t>(snap->seq);
  }
  if (!sculptor) {
    if (engine::Status s = mesh_from_bytes(stored.base, SIZE_MAX, sculptor, options_); !s)
      return engine::internal_error("session " + id_ + ": base unreadable: " + s.message());
  }
  sculptor_ = std::move(sculptor);
  history_.clear();
  checkpoint_seq_ = from_seq;
  seq_ = from_seq;

  std::uint32_t max_key = 0;
  std::size_t replayed = 0;
  engine::Status failed;
  const store::Status read = store_.read_events(
      id_, static_cast<std::int64_t>(from_seq), [&](std::int64_t seq, std::string_view payload) {
        v1::LoggedEvent logged;
        if (!logged.ParseFromArray(payload.data(), static_cast<int>(payload.size()))) {
          failed = engine::internal_error("event " + std::to_string(seq) + " is unreadable");
          return false;
        }
        if (logged.rebase()) {  // a checkpoint by time was taken here
          seq_ = static_cast<std::uint64_t>(seq);
          rebase();
          return true;
        }
        // note: every logged event was applied once; it applies again the same way
        if (logged.event().has_begin() && !logged.author().empty())
          authors_[logged.author()] = {logged.author_name(), logged.participant_id()};
        if (engine::Status s =
                apply_event(logged.participant_id(), logged.author(), logged.event());
            !s)
          log(Level::kWarn, "logged event no longer applies",
              {{"session", id_}, {"seq", seq}, {"error", s.message()}});
        max_key = std::max(max_key, logged.participant_id());
        seq_ = static_cast<std::uint64_t>(seq);
        ++replayed;
        // the live session checkpointed here; the crash came before its checkpoint was stored
        if (checkpoint_due()) rebase();
        return true;
      });
  if (!read) return from_store(read);
  if (!failed) return failed;
  // note: never below an id already handed out (a reload after a store failure keeps the
  // connected participants, who may not have logged anything yet)
  next_participant_id_ = std::max(next_participant_id_.load(), max_key + 1);

  // strokes whose participants are gone: end them, as leave() would have
  for (engine::StrokeKey key : sculptor_->open_strokes()) {
    end_stroke_of(static_cast<std::uint32_t>(key));
  }
  if (!pending_log_.empty()) {
    if (store::Status s =
            store_.append_events(id_, static_cast<std::int64_t>(seq_ - pending_log_.size() + 1),
                                 pending_log_, lease_epoch_);
        !s)
      return from_store(s);
    pending_log_.clear();
  }
  if (checkpoint_due()) rebase();
  // the newest rebuild's bytes are the checkpoint a further restart starts from
  if (checkpoint_seq_ > from_seq && !from_base) {
    if (store::Status s = store_.put_checkpoint(id_, static_cast<std::int64_t>(checkpoint_seq_),
                                                checkpoint_bytes_, lease_epoch_);
        !s)
      log(Level::kWarn, "checkpoint not stored", {{"session", id_}, {"error", s.message()}});
  }
  checkpoint_bytes_.clear();
  checkpoint_time_ = Clock::now();
  pending_acks_.clear();
  pending_dab_arrivals_.clear();
  published_seq_ = seq_;
  sculptor_->mesh().drain_dirty();
  chunks_.fit_grid(sculptor_->mesh());
  reencode_all();
  update_summary();
  if (replayed > 0 || from_seq > 0)
    log(Level::kInfo, "session restored",
        {{"session", id_},
         {"checkpoint_seq", from_seq},
         {"replayed", replayed},
         {"seq", seq_},
         {"faces", sculptor_->mesh().n_live_faces()},
         {"ms", seconds_since(started) * 1e3}});
  return engine::Status::ok();
}

bool Session::checkpoint_due() const {
  return !sculptor_->in_stroke() && seq_ - checkpoint_seq_ >= options_.checkpoint_every;
}

void Session::rebase() {
  if (engine::Status s = sculptor_->rebase(&checkpoint_bytes_); !s) {
    log(Level::kError, "rebase failed", {{"session", id_}, {"error", s.message()}});
    return;
  }
  history_.clear();  // handles renumbered
  checkpoint_seq_ = seq_;
}

bool Session::timed_checkpoint_due() const {
  return options_.checkpoint_interval > Clock::duration::zero() && !sculptor_->in_stroke() &&
         seq_ > checkpoint_seq_ && Clock::now() - checkpoint_time_ >= options_.checkpoint_interval;
}

void Session::maybe_checkpoint() {
  if (!pending_log_.empty() || shut_down_) return;  // only what is durable
  const bool by_count = checkpoint_due();
  if (!by_count && !timed_checkpoint_due()) return;
  const auto t0 = Clock::now();
  if (!by_count) {
    // note: the marker is logged (durable) before the rebase, so a replay of the log
    // rebases exactly here; the strand waits for this one append, every interval
    v1::LoggedEvent marker;
    marker.set_rebase(true);
    marker.set_lease_epoch(lease_epoch_);
    const std::string bytes = marker.SerializeAsString();
    if (store::Status s = store_.append_events(id_, static_cast<std::int64_t>(seq_) + 1,
                                               std::span(&bytes, 1), lease_epoch_);
        !s) {
      if (s.code() == store::StoreCode::kNotOwner || s.code() == store::StoreCode::kUnavailable)
        return stop_serving_lost(s);
      log(Level::kWarn, "checkpoint marker not stored", {{"session", id_}, {"error", s.message()}});
      checkpoint_time_ = Clock::now();  // not again at once
      return;
    }
    ++seq_;
    published_seq_ = seq_;
  }
  checkpoint_time_ = Clock::now();
  rebase();
  if (checkpoint_seq_ != seq_) return;
  if (store::Status s = store_.put_checkpoint(id_, static_cast<std::int64_t>(seq_),
                                              checkpoint_bytes_, lease_epoch_);
      !s) {
    // the session goes on from the rebuilt mesh anyway; a restart replays the log instead
    log(Level::kWarn, "checkpoint not stored", {{"session", id_}, {"error", s.message()}});
  } else if (metrics_) {
    metrics_->checkpoints.inc();
  }
  log(Level::kInfo, "checkpoint",
      {{"session", id_},
       {"seq", seq_},
       {"bytes", checkpoint_bytes_.size()},
       {"ms", seconds_since(t0) * 1e3}});
  checkpoint_bytes_.clear();
  reencode_all();  // chunk ids were renumbered: everyone gets a snapshot
}

void Session::stop_serving_lost(const store::Status& why) {
  const bool moved = why.code() == store::StoreCode::kNotOwner;
  log(Level::kWarn,
      moved ? "lease lost; the session stopped serving"
            : "store unreachable; the session stopped serving",
      {{"session", id_}, {"error", why.message()}});
  const engine::Status reason =
      engine::unavailable(moved ? "session " + id_ + " moved to another replica; reconnect"
                                : "session " + id_ + ": the store is unreachable; reconnect later");
  for (const PendingAck& a : pending_acks_)
    a.participant->outbox().push_error(reason, a.client_seq);
  pending_acks_.clear();
  pending_log_.clear();
  pending_dab_arrivals_.clear();
  shut_down_ = true;
  shut_down_reason_ = reason;
  lost_ = true;
  for (const auto& p : recipients()) p->outbox().close(reason);
}

engine::Status Session::not_persisted(const engine::Status& why) {
  // note: ENOSPC in words: the store says kResourceExhausted for a full disk
  if (why.code() == engine::ErrorCode::kResourceExhausted)
    return engine::unavailable("not persisted: the disk is full (" + why.message() + ")");
  return engine::unavailable("not persisted: " + why.message());
}

// A write the store refused (a failing disk, a full one): what was applied since the last
// durable event is refused and undone by a reload of the durable state, and the session
// refuses events for a backoff (100 ms doubling to 0.5 s while the failures go on, so a healed
// store takes events again within half a second), then takes them again: the next append tells
// whether the store works. A reload that cannot read or write either is tried again at the next
// retry. The participants stay connected; each reload sends them a snapshot.
void Session::reload_after_store_failure(const engine::Status& why) {
  const engine::Status refusal = not_persisted(why);
  for (const PendingAck& a : pending_acks_)
    a.participant->outbox().push_error(refusal, a.client_seq);
  if (!store_failing_ && !store_recovering_) {
    log(Level::kError, "store failing: the session refuses events until its log can be written",
        {{"session", id_}, {"error", refusal.message()}});
    if (metrics_) metrics_->store_failures.inc();
  }
  store_backoff_ =
      store_recovering_ || store_failing_
          ? std::min<Clock::duration>(store_backoff_ * 2, std::chrono::milliseconds(500))
          : std::chrono::milliseconds(100);
  store_recovering_ = false;
  store_failure_ = refusal;
  store_failing_ = true;
  reload_durable_state();
}

void Session::reload_durable_state() {
  pending_acks_.clear();
  pending_log_.clear();
  pending_dab_arrivals_.clear();
  for (const auto& p : recipients()) p->tick_dabs_.clear();
  store_retry_at_ = Clock::now() + store_backoff_;
  engine::Status s = load_from_store();
  store_reloaded_ = s.is_ok();
  if (!s) {
    log(Level::kWarn, "reload of the durable state failed; retrying",
        {{"session", id_}, {"error", s.message()}, {"retry_ms", store_backoff_.count() / 1e6}});
    store_failure_ = not_persisted(s);
    // note: whatever the failed reload left in memory is not durable: never flushed
    pending_log_.clear();
    pending_acks_.clear();
  }
}

void Session::retry_store() {
  if (!store_failing_ || shut_down_ || Clock::now() < store_retry_at_) return;
  if (!store_reloaded_) {
    store_backoff_ = std::min<Clock::duration>(store_backoff_ * 2, std::chrono::milliseconds(500));
    reload_durable_state();
    if (!store_reloaded_) return;
  }
  // note: the events are taken again; the next append says whether the store works
  store_failing_ = false;
  store_recovering_ = true;
}

void Session::store_wrote() {
  if (!store_recovering_) return;
  store_recovering_ = false;
  store_backoff_ = Clock::duration::zero();
  log(Level::kInfo, "store works again: the session's log is written",
      {{"session", id_}, {"seq", seq_}});
  if (metrics_) metrics_->store_recoveries.inc();
}

}  // namespace sculpt::session
