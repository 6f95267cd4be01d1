#pragma once
// SessionStore: the contract of sculpt-server's persistence (docs/server.md, "Persistence").
// The session depends on this interface only; `SqliteStore` (store/sqlite_store.h, the
// embedded default) and `PostgresStore` (store/postgres_store.h, for many replicas) implement
// it, and every implementation passes the conformance suite in
// tests/unit/store/store_conformance.h unchanged.
//
// What is stored, per session: its row (id, display name, creation time, closed flag, the
// hashes of its access keys), its base (a primitive spec or mesh bytes, read as `base_kind` says),
// its event log (seq 1, 2,
// ...: one serialized `sculpt.v1.LoggedEvent` each) and its newest kCheckpointsKept checkpoints
// (the session's checkpoints: opaque mesh bytes, each tagged with the last event it
// includes). On a restart a session comes back as its newest checkpoint + the events after
// it, replayed; the engine's determinism makes the result bit-identical to what was
// acknowledged.
//
// Guarantees every implementation gives:
// - Bytes in, bytes out: bases, events and checkpoints are opaque blobs; any byte value (NUL
//   included) round-trips exactly, and an empty blob stays an empty blob. The store depends
//   on neither protobuf nor the engine.
// - Atomic: every write is all-or-nothing; a refused call writes nothing.
// - Durable: a write that reported ok survives a process kill *and* a power loss or kernel
//   panic, so an event may be acknowledged once its append reported ok.
// - The log has no gaps: a session's seqs are 1, 2, 3, ... in the order appended.
// - Thread-safe: every method may be called from any thread, concurrently. A synchronous
//   call has taken effect when it returns, an async append when its `done` is called.
//   Callbacks (AppendDone, EventVisitor) must not call back into the same store.
// - Typed errors: store-local `Status` codes (same shape as `sculpt::engine::Status`, so the
//   store does not depend on the engine library); the session turns them into its own
//   errors. No method throws. The argument checks (ids, names, sizes, seqs below 1) are
//   made here, before an implementation sees the call, so every implementation refuses a
//   bad argument with the same code and message.
//
// Many processes per store (docs/cluster.md): every session has a lease, held by at most one
// replica at a time, with an epoch that grows at every new holding (the fencing token). A
// write that passes `fence` (the holder's epoch) goes in only while the session's epoch is
// still that one, checked by the store in the same statement as the write: a replica that
// lost its lease (it paused past the expiry, another replica took over) writes nothing and
// hears kNotOwner. fence 0 is no check: the embedded one-process server (SQLite) writes
// unfenced. The lease clock is the store's (the expiry is stored as the store saw it), so
// the replicas' clocks need not agree; a holder stops serving before its own measure of
// the expiry (docs/cluster.md, "Leases").

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace sculpt::store {

inline constexpr std::size_t kMaxPayloadBytes = std::size_t{64} << 20;  // 64 MiB, per blob
inline constexpr std::size_t kMaxIdLength = 64;      // session ids and base kinds
inline constexpr std::size_t kMaxNameBytes = 1024;   // session display names
inline constexpr std::size_t kMaxKeyHashBytes = 64;  // each access key hash
inline constexpr int kCheckpointsKept = 2;  // newest two: the older one is a fallback when the
                                            // newest cannot be loaded

enum class StoreCode {
  kOk = 0,
  kInvalidArgument,     // bad id (see is_valid_id), oversized name or key hash, a seq below 1
  kNotFound,            // unknown session
  kAlreadyExists,       // create_session with a taken id; an event seq already stored
  kFailedPrecondition,  // a gap in the seqs, an append to a closed session, a checkpoint seq
                        // beyond the log or behind the newest checkpoint
  kResourceExhausted,   // a payload above kMaxPayloadBytes; the disk is full
  kNotOwner,            // the lease is held by another replica, or a fenced write's epoch is
                        // no longer the session's (the lease was lost: stop serving it)
  kUnavailable,         // the backend cannot be reached now (connection lost, server down):
                        // the same call may succeed later. Nothing was written, except after
                        // an append whose COMMIT's answer was lost and could not be read
                        // back: that batch may be in the log, so reload the session from the
                        // store before appending to it again (never acknowledge it)
  kInternal,            // the backend failed (I/O error, corrupt file, newer schema, ...)
};

class Status {
 public:
  Status() = default;
  Status(StoreCode code, std::string message) : code_(code), message_(std::move(message)) {}
  static Status ok() { return {}; }

  bool is_ok() const { return code_ == StoreCode::kOk; }
  explicit operator bool() const { return is_ok(); }
  StoreCode code() const { return code_; }
  const std::string& message() const { return message_; }

 private:
  StoreCode code_ = StoreCode::kOk;
  std::string message_;
};

inline Status invalid_argument(std::string m) {
  return {StoreCode::kInvalidArgument, std::move(m)};
}
inline Status not_found(std::string m) { return {StoreCode::kNotFound, std::move(m)}; }
inline Status already_exists(std::string m) { return {StoreCode::kAlreadyExists, std::move(m)}; }
inline Status failed_precondition(std::string m) {
  return {StoreCode::kFailedPrecondition, std::move(m)};
}
inline Status resource_exhausted(std::string m) {
  return {StoreCode::kResourceExhausted, std::move(m)};
}
inline Status internal_error(std::string m) { return {StoreCode::kInternal, std::move(m)}; }
inline Status not_owner(std::string m) { return {StoreCode::kNotOwner, std::move(m)}; }
inline Status unavailable(std::string m) { return {StoreCode::kUnavailable, std::move(m)}; }

// True when `id` matches [A-Za-z0-9_-]{1,64}: safe in file names, URLs and logs.
bool is_valid_id(std::string_view id);

struct SessionInfo {
  std::string id;
  std::string name;
  std::int64_t created_at_ms = 0;  // Unix epoch, milliseconds
  std::int64_t last_seq = 0;       // seq of the newest stored event; 0 when there is none
  bool closed = false;
};

// The hashes of a session's two access keys (session/keys.h makes and checks them): opaque
// bytes to the store, at most kMaxKeyHashBytes each. Both empty: a session without keys (one
// stored before keys existed, schema version 1), which the server opens to the operator only.
struct KeyHashes {
  std::string editor;
  std::string viewer;
  bool empty() const { return editor.empty() && viewer.empty(); }
};

struct StoredSession {
  SessionInfo info;
  std::string base_kind;
  std::string base;  // opaque bytes, exactly as given to create_session
  KeyHashes keys;    // exactly as given to create_session
};

struct Checkpoint {
  std::int64_t seq = 0;  // the last event the checkpoint includes; 0: taken of the base
  std::string payload;
  std::int64_t created_at_ms = 0;  // Unix epoch, milliseconds, when it was stored
};

// A session's lease (docs/cluster.md, "Leases"). A session is created with epoch 0 and no
// holder; every acquire_lease() that succeeds starts a new holding with epoch + 1.
struct Lease {
  std::string owner;       // the holder's replica id ([A-Za-z0-9_-]{1,64}); empty: never held
  std::string address;     // the holder's advertised address (host:port, <= kMaxIdLength * 4
                           // bytes), for a routing hint; may be empty
  std::int64_t epoch = 0;  // the fencing token of the holding
  std::int64_t expires_at_ms = 0;  // Unix epoch ms by the store's clock; <= now: free
  std::int64_t now_ms = 0;         // the store's clock when it answered
  bool held() const { return !owner.empty() && expires_at_ms > now_ms; }
};
inline constexpr std::size_t kMaxAddressBytes = 256;

// Called once with an async append's outcome, on a thread of the store's (or, for a batch
// refused by the argument checks, on the calling thread before append_events_async
// returns); must be quick (post the continuation somewhere).
using AppendDone = std::function<void(Status)>;

// Called once per event in seq order; return false to stop early.
using EventVisitor = std::function<bool(std::int64_t seq, std::string_view payload)>;

class SessionStore {
 public:
  // The store at `location`: "postgresql://..." or "postgres://..." (a libpq connection
  // URI: PostgresStore, store/postgres_store.h), "sqlite:DIR", or a plain directory (the
  // SQLite database `DIR/sculpt.db`, SqliteStore::open, which says what can fail). Null with
  // *error (when non-null) set to one sentence naming the place (never a password) on
  // failure.
  static std::unique_ptr<SessionStore> open(const std::string& location, std::string* error);
  // `location` fit for a log line or a metric: a URI's password replaced by "***".
  static std::string redact(const std::string& location);

  // An implementation's destructor completes every append queued before it (each `done` is
  // called) before it releases the backend.
  virtual ~SessionStore();
  SessionStore(const SessionStore&) = delete;
  SessionStore& operator=(const SessionStore&) = delete;

  // Stores a new open session with no events, no checkpoints, the creation time now, and
  // `base` and `keys` byte-exact. `base_kind` names how `base` is to be read (for example
  // "primitive" or "mesh"); it follows the id rule. Fails with kAlreadyExists when `id` is
  // taken (also by a closed session; the message names the id), kInvalidArgument for a bad
  // id, base kind, a name above kMaxNameBytes or a key hash above kMaxKeyHashBytes,
  // kResourceExhausted for a base above kMaxPayloadBytes.
  Status create_session(const std::string& id, const std::string& name,
                        const std::string& base_kind, std::string_view base,
                        const KeyHashes& keys = {});

  // Every stored session (open and closed), ordered by creation time, then id.
  Status list_sessions(std::vector<SessionInfo>* out);

  // The session's row and its base bytes. kNotFound for an unknown id.
  Status load_session(const std::string& id, StoredSession* out);

  // Marks the session closed: its log and checkpoints stay readable, appends are refused.
  // Closing a closed session is ok. kNotFound for an unknown id.
  Status close_session(const std::string& session_id);

  // Deletes the session, its events and its checkpoints; the id is free again. kNotFound for
  // an unknown id.
  Status delete_session(const std::string& session_id);

  // Appends payloads[i] as seq first_seq + i, atomically (all are stored or none), without
  // waiting. first_seq must be exactly the session's last seq + 1: a seq already stored is
  // refused with kAlreadyExists, a gap with kFailedPrecondition (the message says
  // "expected <last seq + 1>"); a closed session refuses with kFailedPrecondition. An empty
  // batch stores nothing but is still checked. `done` is called exactly once: when the
  // batch is durable, or with the refusal. Batches are committed in the order queued, so
  // one session's batches must be queued in seq order; a refused batch refuses nothing
  // queued beside it. Implementations may commit batches queued together (by any
  // sessions) in one transaction: that is the point of this call. `fence` > 0: stored only
  // while the session's lease epoch is `fence`, else refused with kNotOwner (checked before
  // the seq rule); 0: no check.
  void append_events_async(const std::string& session_id, std::int64_t first_seq,
                           std::vector<std::string> payloads, AppendDone done,
                           std::int64_t fence = 0);

  // append_events_async(), waiting for the outcome: durable when it returns ok.
  Status append_events(const std::string& session_id, std::int64_t first_seq,
                       std::span<const std::string> payloads, std::int64_t fence = 0);

  // Visits the session's events with seq > after_seq, in seq order (after_seq = 0: all):
  // every event appended before the call, as one consistent view. The payload view is
  // valid only during the visit. kNotFound for an unknown id.
  Status read_events(const std::string& session_id, std::int64_t after_seq,
                     const EventVisitor& visit);

  // Stores a checkpoint that includes events 1..seq (seq 0: the base alone) and deletes all
  // but the newest kCheckpointsKept of the session's checkpoints, atomically. `seq` must be
  // <= last_seq and >= the newest stored checkpoint's seq (an equal seq replaces it);
  // kFailedPrecondition otherwise, kInvalidArgument for a negative seq. Allowed on closed
  // sessions. `fence` as for append_events_async().
  Status put_checkpoint(const std::string& session_id, std::int64_t seq, std::string_view payload,
                        std::int64_t fence = 0);

  // The newest checkpoint with seq <= max_seq, or nullopt when there is none. Passing the
  // newest checkpoint's seq - 1 reaches the older kept one, for when the newest fails to load.
  // kNotFound for an unknown id.
  Status latest_checkpoint(const std::string& session_id, std::optional<Checkpoint>* out,
                           std::int64_t max_seq = INT64_MAX);

  // --- leases (docs/cluster.md). `owner` follows the id rule, `address` is at most
  // kMaxAddressBytes, `ttl_ms` is 1..3'600'000 (kInvalidArgument otherwise). kNotFound for
  // an unknown session in every one of them.

  // Starts a new holding for `owner` when the lease is free (never held, expired, released)
  // or already `owner`'s: epoch + 1, expiry = the store's now + ttl_ms, `address` stored.
  // A lease held by another replica is refused with kNotOwner and *out set to that holding
  // (so the caller can name the owner). *out is the lease as it is after the call.
  Status acquire_lease(const std::string& session_id, const std::string& owner,
                       const std::string& address, std::int64_t ttl_ms, Lease* out);
  // Extends the holding (owner, epoch) to the store's now + ttl_ms. Allowed while it is
  // still the session's holding, expired or not (nobody else can have written meanwhile);
  // kNotOwner once another acquire_lease() has succeeded. *out as after the call.
  Status renew_lease(const std::string& session_id, const std::string& owner, std::int64_t epoch,
                     std::int64_t ttl_ms, Lease* out);
  // Ends the holding (owner, epoch) now: the lease is free (owner and address empty), its
  // epoch stays, and renewing it is kNotOwner. Ok when it was already taken over (nothing to
  // release).
  Status release_lease(const std::string& session_id, const std::string& owner, std::int64_t epoch);
  // The session's lease as it is (never held: owner empty, epoch 0).
  Status read_lease(const std::string& session_id, Lease* out);

 protected:
  SessionStore() = default;

 private:
  // An implementation's half of each call above, reached only once the arguments passed
  // the checks (valid ids and base kind, sizes within the limits, seqs not below their
  // minimum); it enforces the rest of the contract: existence, the seq rules, the closed
  // flag, atomicity, durability.
  virtual Status do_create_session(const std::string& id, const std::string& name,
                                   const std::string& base_kind, std::string_view base,
                                   const KeyHashes& keys) = 0;
  virtual Status do_list_sessions(std::vector<SessionInfo>* out) = 0;
  virtual Status do_load_session(const std::string& id, StoredSession* out) = 0;
  virtual Status do_close_session(const std::string& session_id) = 0;
  virtual Status do_delete_session(const std::string& session_id) = 0;
  virtual void do_append_events_async(const std::string& session_id, std::int64_t first_seq,
                                      std::vector<std::string> payloads, AppendDone done,
                                      std::int64_t fence) = 0;
  virtual Status do_read_events(const std::string& session_id, std::int64_t after_seq,
                                const EventVisitor& visit) = 0;
  virtual Status do_put_checkpoint(const std::string& session_id, std::int64_t seq,
                                   std::string_view payload, std::int64_t fence) = 0;
  virtual Status do_latest_checkpoint(const std::string& session_id, std::optional<Checkpoint>* out,
                                      std::int64_t max_seq) = 0;
  virtual Status do_acquire_lease(const std::string& session_id, const std::string& owner,
                                  const std::string& address, std::int64_t ttl_ms, Lease* out) = 0;
  virtual Status do_renew_lease(const std::string& session_id, const std::string& owner,
                                std::int64_t epoch, std::int64_t ttl_ms, Lease* out) = 0;
  virtual Status do_release_lease(const std::string& session_id, const std::string& owner,
                                  std::int64_t epoch) = 0;
  virtual Status do_read_lease(const std::string& session_id, Lease* out) = 0;
};

}  // namespace sculpt::store
