#pragma once
// SessionStore: the persistence layer of sculpt-server (DESIGN.md, "store/").
//
// `--data-dir` holds one SQLite database, `<data_dir>/sculpt.db`, in WAL mode. It keeps
// every session's base (a primitive spec or an uploaded mesh), the stroke log of every
// applied event and periodic snapshots. On restart a session comes back as its newest
// snapshot + the events after it, replayed; the engine's determinism makes the result
// bit-identical to what was acknowledged.
//
// Bytes in, bytes out: events (serialized `sculpt.v1.StrokeEvent`), bases and snapshots
// are opaque blobs here. The store depends on neither protobuf nor the engine; any byte
// value (NUL included) round-trips exactly, and an empty blob stays an empty blob.
//
// Schema (version 1, `kSchemaVersion`; created when absent):
//
//   schema_version(version INTEGER NOT NULL)              -- one row: 1
//   sessions(id            TEXT PRIMARY KEY,              -- [A-Za-z0-9_-]{1,64}
//            name          TEXT NOT NULL,                 -- display name, <= kMaxNameBytes
//            created_at_ms INTEGER NOT NULL,              -- Unix epoch, milliseconds
//            base          BLOB NOT NULL,                 -- the base mesh or its spec, opaque
//            base_kind     TEXT NOT NULL,                 -- how to read `base`, same rule as ids
//            closed        INTEGER NOT NULL)              -- 0 open, 1 closed (read-only log)
//   events(session_id TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
//          seq        INTEGER NOT NULL,                   -- session-wide, 1-based, no gaps
//          payload    BLOB NOT NULL,                      -- one serialized StrokeEvent
//          PRIMARY KEY(session_id, seq)) WITHOUT ROWID
//   snapshots(session_id    TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
//             seq           INTEGER NOT NULL,             -- last event included (0: the base)
//             payload       BLOB NOT NULL,                -- opaque engine snapshot
//             created_at_ms INTEGER NOT NULL,
//             PRIMARY KEY(session_id, seq))
//
// The database also carries `PRAGMA application_id = kApplicationId`, so a foreign SQLite
// file in the data directory is refused instead of being written into.
//
// Durability: `PRAGMA synchronous=FULL`. Every write method commits its own transaction and
// SQLite fsyncs the WAL before the commit returns, so an event is durable (survives a
// process kill *and* a power loss or kernel panic) once append_event()/append_events()
// returns ok: the caller may acknowledge it then. The cost is one fdatasync of the WAL per
// commit: measured on the development VM (ext4 on virtio, 1000 appends), a 200-byte
// append_event takes 0.28-0.34 ms median and a 10-event append_events 0.23-0.26 ms in all,
// but ~4 ms for either while the disk is busy with other work (p90 is ~4 ms under load);
// a spinning disk or a network volume costs several ms per commit. That is why append_events()
// exists: a session batches a flush's events into one transaction and pays one fsync for
// all of them; and why appends are group-committed by one writer thread: the batches that
// arrive from every session while a commit runs are committed together in the next one
// (one fsync for all; a refused batch is retried alone so it refuses nothing else).
// (`synchronous=NORMAL` would skip that fsync and still survive a process kill, but could
// lose the last commits on power loss; we do not trade that away.)
// Reproduce the figures with
//   sculpt_unit_tests --gtest_also_run_disabled_tests --gtest_filter='*DurableAppendCost*'
//
// Errors: store-local typed errors (`sculpt::store::Status`, same shape as
// `sculpt::engine::Status`) so the store does not depend on the engine library; net/ maps
// the codes to gRPC statuses like the engine's. No method throws; a rejected call writes
// nothing (each write is one transaction, rolled back on any failure).
//
// Thread-safety: internally synchronized. One mutex guards the connection (opened with
// SQLITE_OPEN_NOMUTEX: the store's mutex is the only lock), so sessions running on a thread
// pool may share one SessionStore; calls are serialized. Appends are committed by one
// writer thread the store owns (append_events waits for it; append_events_async does not),
// so the sessions' disk waits never hold a pool thread. A read_events() callback runs with
// that mutex held: it must not call back into the same store (it would deadlock).
//
// One process per data directory: two servers on one `sculpt.db` would both keep a
// consistent database (SQLite locks) but interleave session ids and seqs meaninglessly.

#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <thread>
#include <utility>
#include <vector>

struct sqlite3;
struct sqlite3_stmt;

namespace sculpt::store {

inline constexpr int kSchemaVersion = 1;
inline constexpr std::int32_t kApplicationId = 0x53434C50;  // "SCLP"
inline constexpr std::size_t kMaxPayloadBytes = std::size_t{64} << 20;  // 64 MiB, per blob
inline constexpr std::size_t kMaxIdLength = 64;      // session ids and base kinds
inline constexpr std::size_t kMaxNameBytes = 1024;   // session display names
inline constexpr int kSnapshotsKept = 2;  // newest two: the older one is a fallback when the
                                          // newest cannot be loaded

enum class StoreCode {
  kOk = 0,
  kInvalidArgument,     // bad id (see is_valid_id), oversized name
  kNotFound,            // unknown session
  kAlreadyExists,       // create_session with a taken id; an event seq already stored
  kFailedPrecondition,  // a gap in the seqs, an append to a closed session, a snapshot seq
                        // beyond the log or behind the newest snapshot
  kResourceExhausted,   // a payload above kMaxPayloadBytes; the disk is full
  kInternal,            // SQLite failed (I/O error, corrupt file, newer schema, ...)
};

// "OK", "INVALID_ARGUMENT", ... (the gRPC spelling).
const char* store_code_name(StoreCode code);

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

// True when `id` matches [A-Za-z0-9_-]{1,64}: safe in file names, URLs and logs.
bool is_valid_id(std::string_view id);

struct SessionInfo {
  std::string id;
  std::string name;
  std::int64_t created_at_ms = 0;  // Unix epoch, milliseconds
  std::int64_t last_seq = 0;       // seq of the newest stored event; 0 when there is none
  bool closed = false;
};

struct StoredSession {
  SessionInfo info;
  std::string base_kind;
  std::string base;  // opaque bytes, exactly as given to create_session
};

struct StoredEvent {
  std::int64_t seq = 0;
  std::string payload;
};

struct Snapshot {
  std::int64_t seq = 0;  // the last event the snapshot includes; 0: taken of the base
  std::string payload;
  std::int64_t created_at_ms = 0;
};

// What the connection actually runs with, as SQLite reports it (for the startup log line
// and the tests).
struct StoreSettings {
  std::string path;          // <data_dir>/sculpt.db
  std::string journal_mode;  // "wal"
  int synchronous = 0;       // 2 = FULL
  bool foreign_keys = false;
  int schema_version = 0;
};

// Called on the store's writer thread with an async append's outcome; must be quick (post
// the continuation somewhere) and must not call back into the store.
using AppendDone = std::function<void(Status)>;

// Called once per event in seq order; return false to stop early.
using EventVisitor = std::function<bool(std::int64_t seq, std::string_view payload)>;

class SessionStore {
 public:
  // Creates `data_dir` (and its parents) if missing, opens or creates `<data_dir>/sculpt.db`,
  // switches it to WAL, synchronous=FULL, foreign keys on, and creates the schema when
  // absent. Returns null and sets *error (when non-null) to a sentence naming the file on
  // failure: the directory cannot be created, the file is not a SQLite database or belongs
  // to another application, its schema version is newer than kSchemaVersion (written by a
  // newer sculpt-server), or the file system refuses WAL.
  static std::unique_ptr<SessionStore> open(const std::string& data_dir, std::string* error);

  ~SessionStore();
  SessionStore(const SessionStore&) = delete;
  SessionStore& operator=(const SessionStore&) = delete;

  // Stores a new open session with no events. `base_kind` names how `base` is to be read
  // (for example "primitive" or "mesh"); it follows the id rule. Fails with kAlreadyExists
  // when `id` is taken (also by a closed session), kInvalidArgument for a bad id, base kind
  // or a name above kMaxNameBytes, kResourceExhausted for a base above kMaxPayloadBytes.
  Status create_session(const std::string& id, const std::string& name,
                        const std::string& base_kind, std::string_view base);

  // Every stored session (open and closed), ordered by creation time, then id.
  Status list_sessions(std::vector<SessionInfo>* out);

  // The session's row and its base bytes. kNotFound for an unknown id.
  Status load_session(const std::string& id, StoredSession* out);

  // Seq of the session's newest event (0 when it has none). kNotFound for an unknown id.
  Status last_seq(const std::string& session_id, std::int64_t* out);

  // Appends one event. `seq` must be exactly last_seq + 1: a seq already stored is refused
  // with kAlreadyExists, a gap with kFailedPrecondition, and nothing is written. A closed
  // session refuses appends (kFailedPrecondition). Durable when it returns ok.
  Status append_event(const std::string& session_id, std::int64_t seq, std::string_view payload);

  // Appends payloads[i] as seq first_seq + i, all in one transaction (one fsync): either all
  // are stored or none. first_seq follows append_event's rule; an empty batch is a no-op
  // that still checks the session and the seq. Durable when it returns ok.
  Status append_events(const std::string& session_id, std::int64_t first_seq,
                       std::span<const std::string> payloads);

  // append_events() without waiting: the batch is queued for the writer thread, which
  // commits batches in the order queued (so one session's batches must be queued in seq
  // order) and calls `done` with the outcome once it is durable or refused; a batch refused
  // by validation calls `done` at once, on the calling thread. The store's destructor
  // commits everything queued before it returns.
  void append_events_async(const std::string& session_id, std::int64_t first_seq,
                           std::vector<std::string> payloads, AppendDone done);

  // Visits the session's events with seq > after_seq, in seq order (after_seq = 0: all).
  // The payload view is valid only during the call. kNotFound for an unknown id.
  Status read_events(const std::string& session_id, std::int64_t after_seq,
                     const EventVisitor& visit);
  // The same, collected: `out` is cleared first.
  Status read_events(const std::string& session_id, std::int64_t after_seq,
                     std::vector<StoredEvent>* out);

  // Stores a snapshot that includes events 1..seq (seq 0: the base alone) and deletes all
  // but the newest kSnapshotsKept of the session's snapshots, in one transaction. `seq` must
  // be <= last_seq and >= the newest stored snapshot's seq (an equal seq replaces it);
  // kFailedPrecondition otherwise. Allowed on closed sessions.
  Status put_snapshot(const std::string& session_id, std::int64_t seq, std::string_view payload);

  // The newest snapshot with seq <= max_seq, or nullopt when there is none. Passing the
  // newest snapshot's seq - 1 reaches the older kept one, for when the newest fails to load.
  // kNotFound for an unknown id.
  Status latest_snapshot(const std::string& session_id, std::optional<Snapshot>* out,
                         std::int64_t max_seq = INT64_MAX);

  // Marks the session closed: its log and snapshots stay readable, appends are refused.
  // Closing a closed session is ok. kNotFound for an unknown id.
  Status close_session(const std::string& session_id);

  // Deletes the session, its events and its snapshots. kNotFound for an unknown id.
  Status delete_session(const std::string& session_id);

  // Append transactions committed so far: concurrent appends share one (group commit), so
  // under load this grows slower than the number of append calls.
  std::uint64_t commits() const;

  // The connection's effective settings, queried from SQLite.
  Status settings(StoreSettings* out);

  const std::string& path() const { return path_; }

 private:
  enum Stmt : int;
  class Statement;
  class Transaction;

  SessionStore(sqlite3* db, std::string path);
  Status prepare_all();
  sqlite3_stmt* stmt(Stmt s);
  Status sqlite_error(const char* what) const;
  Status exec(const char* sql, const char* what);

  // Requires mutex_ held. The session's closed flag and last seq; kNotFound if unknown.
  Status lookup(const std::string& session_id, bool* closed, std::int64_t* last_seq);
  // One batch queued for the writer thread.
  struct PendingAppend {
    std::string session_id;
    std::int64_t first_seq = 0;
    std::vector<std::string> payloads;
    AppendDone done;
    Status result;
  };
  Status append_and_wait(const std::string& session_id, std::int64_t first_seq,
                         std::vector<std::string> payloads);
  void run_writer();
  // Requires mutex_ held. Commits the batches in one transaction; when one is refused,
  // commits each on its own so the refusal is that batch's alone. Sets every result.
  void commit_group(std::span<PendingAppend> group);
  // Requires mutex_ held and a transaction open: checks the seq rule and inserts.
  Status insert_batch(const PendingAppend& batch);

  mutable std::mutex mutex_;
  sqlite3* db_ = nullptr;
  std::string path_;
  std::uint64_t commits_ = 0;  // write transactions of appends committed
  std::vector<sqlite3_stmt*> stmts_;

  std::mutex queue_mutex_;  // guards queue_ and stopping_; never held with mutex_
  std::condition_variable queue_ready_;
  std::vector<PendingAppend> queue_;
  bool stopping_ = false;
  std::thread writer_;  // last: starts once everything above exists
};

}  // namespace sculpt::store
