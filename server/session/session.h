#pragma once
// Session: one live sculpting session (docs/server.md, "A session"). It owns the authoritative
// mesh (an engine::Sculptor), applies the events of every participant in arrival order on
// its strand, logs each applied event durably before acknowledging it, and at each flush
// encodes every chunk that changed (once per flush) and hands the delta to every
// recipient's coalescing Outbox.
//
// Order of one flush: drain the dirty chunks and encode them on the session grid, and hand
// the events applied since the last flush to the store's writer (one transaction, one
// fsync, shared with the other sessions' flushes); when the append returns -> acks -> the
// Delta to every recipient (also when no chunk changed but the seq advanced, so a client
// can tell it is up to date; re-grid and a full snapshot to everyone instead when the mesh
// left the grid) -> presence -> a checkpoint when due. Nothing is acknowledged or shown
// before it is durable. While the append runs, the strand keeps applying events; they go
// in the next flush. A flush starts when no event waits behind the one just applied (so a
// lone dab goes out at once and, under load, the events queued meanwhile share a flush),
// or a tick period after the last one.
//
// Checkpoints: after the first event that leaves no stroke open at least `checkpoint_every`
// events after the previous checkpoint (a rule on the event sequence alone, never on tick
// timing), the session rebases (engine::Sculptor::rebase: the mesh rebuilt from its exact
// bytes) and stores those bytes. A restart (Session::restore) loads the newest checkpoint
// and replays the log after it, rebasing where the rule says, so the restored mesh is
// bit-identical to the live one, and `sculpt-server replay --checkpoint-every N` of the
// same events gives it too. The price: undo history does not reach back past a
// checkpoint, and every recipient gets a full snapshot (chunk ids are renumbered).
//
// Concurrency: the public methods may be called from any thread; they post to the strand.
// submit() admits on the calling thread, before posting: the sender's message rate, then its
// work budget (session/work_budget.h: estimated engine time, and a bound on its events not
// yet handled). On the strand a dab estimated above max_dab_ms, or one that could grow the
// server past its memory budget, is refused before the engine sees it; the events of a
// participant that has left, or of a session shutting down, are dropped unapplied (they
// were never acknowledged).
//
// Files, one concern each: session.cpp (construction, GetSession, Export, shutdown),
// session_events.cpp (applying events and strokes), session_flush.cpp (the flush pipeline:
// log append, encode, landing; with session/publication.h), session_checkpoint.cpp
// (create, restore, checkpoints, reload), session_participants.cpp (join, leave, presence;
// with session/participant.h). The encoded chunks are a ChunkCache (session/chunk_cache.h).

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "adapter/authored_history.h"
#include "engine/errors.h"
#include "engine/sculptor.h"
#include "sculpt/v1/sculpt.pb.h"
#include "session/chunk_cache.h"
#include "session/keys.h"
#include "session/memory_budget.h"
#include "session/participant.h"
#include "session/publication.h"
#include "session/session_metrics.h"
#include "session/thread_pool.h"
#include "session/work_budget.h"
#include "store/session_store.h"

namespace sculpt::session {

struct SessionOptions {
  std::size_t max_session_faces = 5'000'000;  // a base above it is refused, so is a dab beyond it
  double max_events_per_second = 1000.0;      // per participant; burst of the same size
  WorkLimits work;           // per participant: engine ms per second, burst, queued events
  double max_dab_ms = 50.0;  // a dab whose estimated engine time is above it is refused
  // A dab estimated above it runs in the pool's heavy lane (session/thread_pool.h), which
  // always leaves one thread to the cheap work of the other sessions.
  double heavy_dab_ms = 5.0;
  MemoryBudget* memory = nullptr;           // the server's (the registry owns it); null: no limit
  std::uint64_t checkpoint_every = 20'000;  // events between checkpoints
  // Also a checkpoint once this long has passed since the last one with events applied
  // meanwhile (zero: never): a replica's sessions (docs/cluster.md) so that a takeover
  // replays a bounded log. Marked in the log (LoggedEvent.rebase), so a replay rebases there
  // too.
  Clock::duration checkpoint_interval{0};
  int position_bits = 14;  // the session grid's quantization
  int normal_bits = 10;
  int encode_speed = 7;  // Draco speed for live deltas
  // The ticker flushes a session with pending work every period; a strand busy with a
  // backlog of events also flushes itself once a period has passed since its last flush,
  // so acks and deltas keep flowing under overload.
  std::chrono::steady_clock::duration tick_period = std::chrono::milliseconds(16);
  // Overload (docs/server.md, "Overload"): a session whose oldest unpublished dab has waited
  // `lag` coalesces for an effective tick of lag / 2, within [tick_period, kMaxCoalescedTicks
  // tick periods], so that each chunk is encoded once for more dabs while it is behind; its
  // participants are told (Presence.server_busy) while the lag is above busy_lag, until it
  // is under half of it.
  std::chrono::steady_clock::duration busy_lag = std::chrono::milliseconds(250);
};
inline constexpr int kMaxCoalescedTicks = 8;

// What ListSessions shows; readable from any thread.
struct SessionSummary {
  std::string id;
  std::string name;
  std::int64_t created_at_ms = 0;
  std::uint64_t seq = 0;
  std::uint32_t faces = 0;
  std::uint32_t participants = 0;
};

// The summary on the wire (GetSession adds the fingerprint and the replica checksum).
v1::SessionInfo to_session_info(const SessionSummary& summary);

class Session : public std::enable_shared_from_this<Session> {
 public:
  // A new session on `base` (already validated against the face limit) with the hashes of
  // its keys. Stores it (the base as exact mesh bytes) and encodes every chunk. Fails with
  // the store's error.
  static engine::Status create(const std::string& id, const std::string& name, engine::TriMesh base,
                               const store::KeyHashes& keys, store::SessionStore& store,
                               ThreadPool& pool, const SessionOptions& options,
                               SessionMetrics* metrics, std::shared_ptr<Session>* out);

  // A stored session: newest loadable checkpoint (else the base) + the log after it; strokes
  // left open are ended (and the ends logged). `lease_epoch` > 0: the replica's holding of
  // the session's lease (docs/cluster.md), the fence of every write it makes; 0: unfenced.
  // `from_base`: ignore the checkpoints and replay the whole log (sculpt-server replay
  // --store, the check that the log reproduces the mesh).
  static engine::Status restore(const std::string& id, store::SessionStore& store, ThreadPool& pool,
                                const SessionOptions& options, SessionMetrics* metrics,
                                std::shared_ptr<Session>* out, std::int64_t lease_epoch = 0,
                                bool from_base = false);

  ~Session();

  const std::string& id() const { return id_; }
  SessionSummary summary() const;
  // What `key` opens of this session (session/keys.h); kNone for every key of a session
  // without keys (one stored before keys existed).
  KeyRole key_role(std::string_view key) const { return session::key_role(keys_, key); }
  bool has_keys() const { return !keys_.empty(); }

  // A new participant (viewer: a watcher, id 0) with a display name. Its outbox gets
  // Joined, then a Snapshot, or the Delta since `resume_after_seq` when the session can
  // still give one, then Presence. `author`: whose strokes it undoes and redoes
  // (Hello.author, checked by the caller); empty: a fresh one, told in Joined.author.
  // Returns null when the session is shutting down.
  std::shared_ptr<Participant> join(const std::string& display_name, std::uint64_t resume_after_seq,
                                    bool viewer, std::string author = {});
  // The participant is gone: its open stroke is ended, its outbox closed.
  void leave(const std::shared_ptr<Participant>& participant);
  // An event or a cursor from `participant`. Refused (an EventError in its outbox,
  // nothing changed) when invalid, out of order, or beyond its event rate or work budget.
  // Returns how long the sender's connection should wait before reading its next message
  // (0 but after a refusal by the work budget: until the budget has refilled for it, at most
  // kMaxReadPause), so that a flood waits in the sender's own connection and costs the
  // server at most 1 / kMaxReadPause refusals per second.
  Clock::duration submit(const std::shared_ptr<Participant>& participant,
                         const v1::ClientMessage& message);
  static constexpr std::chrono::milliseconds kMaxReadPause{50};

  // Posts a flush when events, changes or presence are pending (the registry's ticker).
  void tick();

  // GetSession: flushes, then reports the published state with its mesh fingerprint and
  // replica checksum.
  void describe(std::function<void(v1::SessionInfo)> done);
  // Export: flushes, then the current mesh in `format`.
  void export_mesh(v1::UploadedMesh::Format format,
                   std::function<void(engine::Status, v1::ExportResponse)> done);

  // Idle unload (the registry's --idle-unload): true when no participant or viewer is
  // attached and none left, and no GetSession or Export came, within `idle`; from then on
  // join() refuses (null) and the registry calls shutdown() and drops the session. A later
  // restore() gives it back bit-identical, as a restart would.
  bool begin_unload(Clock::duration idle);

  // Flushes (the log is then complete), then closes every outbox with UNAVAILABLE; `done`
  // runs on the strand when finished. No checkpoint: a restart replays the log since the
  // last one and so reproduces this very mesh, handle for handle.
  void shutdown(std::function<void()> done);
  // DeleteSession's half: flushes, then closes every outbox with NOT_FOUND "session deleted";
  // from then on nothing reaches the store (the registry deletes the session there once
  // `done` ran) and every event is refused with that status.
  void end_deleted(std::function<void()> done);
  // The replica stops serving the session (its lease is ending or was lost, docs/cluster.md):
  // flushes what it can (a fenced append refused because the lease is gone refuses those
  // events), then closes every outbox with UNAVAILABLE `reason` so that clients reconnect
  // through the proxy to the new owner. `done` runs on the strand.
  void end_serving(engine::Status reason, std::function<void()> done);
  // True once the store refused a write because the lease is gone (kNotOwner) or the store
  // could not be reached (kUnavailable): the session stopped serving by itself (its
  // outboxes closed with UNAVAILABLE) and its owner drops it (docs/cluster.md, "Failures").
  bool lost() const { return lost_; }
  // True from a write the store refused (a failing or full disk) until an append lands again:
  // events are refused with UNAVAILABLE ("not persisted: ...", never left unanswered) for a
  // backoff of 100 ms doubling to 0.5 s, the durable state is reloaded (a snapshot to
  // everyone), then events are taken again and the next append tells whether the store
  // works. The participants stay connected throughout.
  bool store_failing() const { return store_failing_ || store_recovering_; }
  std::int64_t lease_epoch() const { return lease_epoch_; }

  // Overload, readable from any thread (the registry's /metrics gauges): how long the oldest
  // dab applied and not yet published has waited (zero when everything is published), the
  // effective tick the session coalesces for, and whether its participants are told it is
  // busy.
  double lag_seconds() const;
  Clock::duration effective_tick() const { return Clock::duration(effective_tick_.load()); }
  bool busy() const { return busy_.load(); }

 private:
  Session(std::string id, std::string name, std::int64_t created_at_ms, store::KeyHashes keys,
          store::SessionStore& store, ThreadPool& pool, const SessionOptions& options,
          SessionMetrics* metrics, std::int64_t lease_epoch);
  // shutdown() and end_deleted(): flush, then every outbox closed with `reason`
  void close(engine::Status reason, std::function<void()> done);

  // --- events and strokes (session_events.cpp), on the strand ---------------------------
  // A participant's message: a cursor, or an event applied, logged (pending_log_) and
  // acknowledged at the next flush; refused with an EventError, nothing changed.
  // `charged_ms`: what admission took from the sender's work budget, settled here.
  void handle(const std::shared_ptr<Participant>& p, const v1::ClientMessage& message,
              Clock::time_point arrival, double charged_ms);
  // A dab's refusal before the engine sees it: estimated above max_dab_ms, or growth that
  // does not fit the memory budget. OK when it may be applied; `estimate_ms` gets the model's.
  engine::Status admit_dab(const Participant& p, const v1::Dab& dab, double* estimate_ms) const;
  // The wire event through the engine, validated there; stroke `key` is the participant's,
  // undo and redo act on `author`'s steps (history_).
  engine::Status apply_event(std::uint32_t key, const std::string& author,
                             const v1::StrokeEvent& event);
  // an applied event, logged with its author (and, for a begin, the author's display name)
  void record(std::uint32_t key, const v1::StrokeEvent& event, const std::string& author = {},
              const std::string& author_name = {});
  void end_stroke_of(std::uint32_t key);  // applied and recorded
  // How an undo refusal names `author`: "bob (participant 3)", "... who has left".
  std::string author_name(const std::string& author) const;

  // --- the flush pipeline (session_flush.cpp), on the strand ----------------------------
  // One part of `pub` finished (any thread); the last one posts on_done() and sets `done`.
  static void finish_part(const std::weak_ptr<Session>& weak,
                          const std::shared_ptr<Publication>& pub);
  // Everything applied durable and published when it returns: it waits on this pool thread
  // for the store (the rare flushes: join, leave, GetSession, Export, shutdown, a due
  // checkpoint).
  void flush();
  // The hot path's flush: hands the events to the store's writer and the chunks to a pool
  // thread, and returns; publishes when they are durable and encoded. While one is in
  // flight, the next waits for it to land.
  void flush_async();
  void start_flush(bool wait);
  void prepare_changes(Publication& pub);  // drains the dirty chunks, extracts their geometry
  void settle();                           // waits for the flush in flight and lands it
  bool land_if_done();                     // lands the flush in flight if it is done
  void on_done(const std::shared_ptr<Publication>& pub);
  void land(Publication& pub);  // acks, Delta, presence, checkpoint
  void publish(Publication& pub);
  void regrid_and_publish(Publication& pub);
  void reencode_all();  // new grid or rebuilt mesh: every chunk, then a snapshot to all
  // The lag of the oldest unpublished dab, and from it the effective tick and the busy flag
  // (a Presence when it changes); after every applied dab and every landing.
  void update_lag();
  bool coalescing() const { return effective_tick() > options_.tick_period; }
  // A flush is due: a tick (the effective one) passed since the last, or, unless the session
  // coalesces, nothing waits behind the event just handled.
  bool flush_due() const;

  // --- checkpoints, restore, reload (session_checkpoint.cpp), on the strand -------------
  engine::Status load_from_store(bool from_base = false);  // restore()'s work; also after a
                                                           // store failure
  bool checkpoint_due() const;
  bool timed_checkpoint_due() const;  // checkpoint_interval passed with events since the last
  // A write the store refused because the lease is gone or the store is unreachable: every
  // unacknowledged event refused with UNAVAILABLE, every outbox closed, lost() true.
  void stop_serving_lost(const store::Status& why);
  void rebase();  // the engine's rebase, at seq_: the next checkpoint's bytes
  void maybe_checkpoint();
  void reload_after_store_failure(const engine::Status& why);
  void retry_store();           // the failing state's retry, on the strand (the ticker)
  void reload_durable_state();  // load_from_store() for reload_after_store_failure()
  void store_wrote();           // an append landed: a failing store works again
  // "not persisted: the disk is full (...)" or "not persisted: <message>"
  static engine::Status not_persisted(const engine::Status& why);
  static engine::Status from_store(const store::Status& s);

  // --- participants and presence (session_participants.cpp), on the strand --------------
  void welcome(const std::shared_ptr<Participant>& p, std::uint64_t resume_after_seq);
  void send_presence();
  void update_summary();
  std::vector<std::shared_ptr<Participant>> recipients() const;

  const std::string id_;
  const std::string name_;
  const std::int64_t created_at_ms_;
  const store::KeyHashes keys_;
  const std::int64_t lease_epoch_;  // the fence of every write; 0: unfenced
  store::SessionStore& store_;
  const SessionOptions options_;
  SessionMetrics* const metrics_;  // may be null
  ThreadPool& pool_;
  const std::shared_ptr<Strand> strand_;

  // strand state
  std::optional<engine::Sculptor> sculptor_;
  adapter::AuthoredHistory history_;  // of sculptor_, cleared whenever it is rebuilt
  struct AuthorSeen {
    std::string name;
    std::uint32_t participant_id = 0;
  };
  std::map<std::string, AuthorSeen> authors_;  // newest display name and id of each author
  ChunkCache chunks_;                          // the encoded chunks on the session grid
  std::uint64_t seq_ = 0;                      // newest applied event
  std::uint64_t published_seq_ = 0;            // newest event durable and sent
  std::uint64_t checkpoint_seq_ = 0;
  Clock::time_point checkpoint_time_ = Clock::now();  // of the last checkpoint (or the load)
  std::string checkpoint_bytes_;          // of the rebase at checkpoint_seq_, until stored
  std::vector<std::string> pending_log_;  // LoggedEvent bytes of the seqs up to seq_ not yet
                                          // handed to the store
  std::shared_ptr<Publication> in_flight_;
  std::vector<PendingAck> pending_acks_;
  std::vector<Clock::time_point> pending_dab_arrivals_;
  std::map<std::uint32_t, std::shared_ptr<Participant>> participants_;
  std::vector<std::shared_ptr<Participant>> viewers_;
  std::atomic<std::uint32_t> next_participant_id_{1};
  bool presence_dirty_ = false;
  bool shut_down_ = false;
  engine::Status shut_down_reason_;  // what events get once shut_down_
  std::uint64_t memory_bytes_ = 0;   // this session's share of options_.memory, as reported
  Clock::time_point last_flush_ = Clock::now();

  // attached participants and viewers, and the last join, leave, GetSession or Export: what
  // begin_unload() looks at; attach_mutex_ orders join() against begin_unload()
  std::mutex attach_mutex_;
  std::size_t attached_ = 0;
  std::atomic<Clock::rep> last_active_{Clock::now().time_since_epoch().count()};
  void touch() { last_active_ = Clock::now().time_since_epoch().count(); }

  // overload: the arrival of the oldest dab not yet published (0: none), the effective tick
  std::atomic<Clock::rep> oldest_unpublished_{0};
  std::atomic<Clock::rep> effective_tick_{options_.tick_period.count()};
  std::atomic<bool> busy_{false};
  std::uint32_t lag_ms_told_ = 0;  // strand: Presence.lag_ms, the lag when busy began
  // events posted to the strand and not yet handled, and the arrival of the oldest of them
  // (after a handled one: that one's, at most one arrival gap early): the lag of a strand
  // that gets no thread at all
  mutable std::mutex queue_mutex_;
  std::size_t queued_ = 0;
  Clock::time_point oldest_queued_;
  Clock::time_point oldest_pending() const;  // the older of the two, max() when none

  std::atomic<bool> tick_posted_{false};
  std::atomic<bool> work_pending_{false};
  std::atomic<bool> closing_{false};
  std::atomic<bool> lost_{false};
  std::atomic<bool> store_failing_{false};     // events refused (a backoff after a failure)
  std::atomic<bool> store_recovering_{false};  // events taken again, no append landed yet
  bool store_reloaded_ = false;                // strand: the durable state is in memory
  engine::Status store_failure_;               // strand: why, for the refusals
  Clock::time_point store_retry_at_;           // strand: the next reload attempt
  Clock::duration store_backoff_{};            // strand
  std::atomic<bool> retry_posted_{false};

  mutable std::mutex summary_mutex_;
  SessionSummary summary_;
};

}  // namespace sculpt::session
