#pragma once
// SqliteStore: the SessionStore (store/session_store.h) sculpt-server runs on.
//
// `--data-dir` holds one SQLite database, `<data_dir>/sculpt.db`, in WAL mode.
//
// Schema (version 3, `kSchemaVersion`; created when absent):
//
//   schema_version(version INTEGER NOT NULL)              -- one row: 3
//   sessions(id            TEXT PRIMARY KEY,              -- [A-Za-z0-9_-]{1,64}
//            name          TEXT NOT NULL,                 -- display name, <= kMaxNameBytes
//            created_at_ms INTEGER NOT NULL,              -- Unix epoch, milliseconds
//            base          BLOB NOT NULL,                 -- the base mesh or its spec, opaque
//            base_kind     TEXT NOT NULL,                 -- how to read `base`, same rule as ids
//            closed        INTEGER NOT NULL,              -- 0 open, 1 closed (read-only log)
//            editor_key_hash BLOB,                        -- KeyHashes, opaque; NULL: none
//            viewer_key_hash BLOB)
//   events(session_id TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
//          seq        INTEGER NOT NULL,                   -- session-wide, 1-based, no gaps
//          payload    BLOB NOT NULL,                      -- one serialized LoggedEvent
//          PRIMARY KEY(session_id, seq)) WITHOUT ROWID
//   checkpoints(session_id    TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
//             seq           INTEGER NOT NULL,             -- last event included (0: the base)
//             payload       BLOB NOT NULL,                -- opaque engine checkpoint
//             created_at_ms INTEGER NOT NULL,
//             PRIMARY KEY(session_id, seq))
//   leases(session_id    TEXT PRIMARY KEY REFERENCES sessions(id) ON DELETE CASCADE,
//          owner         TEXT NOT NULL,                   -- replica id; '' once released
//          address       TEXT NOT NULL,                   -- its advertised host:port, or ''
//          epoch         INTEGER NOT NULL,                -- the fencing token, +1 per holding
//          expires_at_ms INTEGER NOT NULL,                -- by this machine's clock
//          wanted_by     TEXT NOT NULL,                   -- a replica that asked for it, or ''
//          wanted_at_ms  INTEGER NOT NULL) WITHOUT ROWID  -- when it asked
//   A session never leased has no row (Lease: owner empty, epoch 0).
//
// The database also carries `PRAGMA application_id = kApplicationId`, so a foreign SQLite
// file in the data directory is refused instead of being written into. A file written by
// an earlier build restores unchanged: tests/data/store/ keeps one, and
// tests/unit/store/sqlite_store_test.cpp opens it.
//
// Migrations, in open()'s schema transaction, one step per version: version 1 (before access
// keys) gets the two key hash columns, NULL for its sessions (a session without keys:
// KeyHashes empty); version 2 (before leases) gets the empty leases table. Nothing else
// changes, so their sessions restore bit for bit.
//
// Leases and fences: each lease call is one BEGIN IMMEDIATE transaction (read, decide,
// write), and a fenced append or checkpoint compares the epoch inside the transaction that
// writes. The write lock is the file's, so two SqliteStore objects on one directory (two
// processes on one machine) see one order of holdings; the clock is the machine's.
//
// Durability: `PRAGMA synchronous=FULL`. Every write method commits its own transaction and
// SQLite fsyncs the WAL before the commit returns, so an event is durable (survives a
// process kill *and* a power loss or kernel panic) once its append reported ok: the caller
// may acknowledge it then. The cost is one fdatasync of the WAL per commit: measured on the
// development VM (ext4 on virtio, 1000 appends), a 200-byte one-event append takes
// 0.28-0.34 ms median and a 10-event append 0.23-0.26 ms in all, but ~4 ms for either while
// the disk is busy with other work (p90 is ~4 ms under load); a spinning disk or a network
// volume costs several ms per commit. That is why appends take batches: a session batches a
// flush's events into one transaction and pays one fsync for all of them; and why appends
// are group-committed by one writer thread: the batches that arrive from every session
// while a commit runs are committed together in the next one (one fsync for all; a refused
// batch is retried alone so it refuses nothing else).
// (`synchronous=NORMAL` would skip that fsync and still survive a process kill, but could
// lose the last commits on power loss; we do not trade that away.)
// Reproduce the figures with
//   sculpt_unit_tests --gtest_also_run_disabled_tests --gtest_filter='*DurableAppendCost*'
//
// Thread-safety: one mutex guards the connection (opened with SQLITE_OPEN_NOMUTEX: the
// store's mutex is the only lock), so calls are serialized. Appends are committed by the
// writer thread the store owns, so the sessions' disk waits never hold a pool thread; an
// append's `done` runs on that thread. A read_events() visitor runs with the mutex held.

#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "store/session_store.h"

struct sqlite3;
struct sqlite3_stmt;

namespace sculpt::store {

inline constexpr int kSchemaVersion = 3;
inline constexpr std::int32_t kApplicationId = 0x53434C50;  // "SCLP"

// What the connection actually runs with, as SQLite reports it (for the startup log line
// and the tests).
struct StoreSettings {
  std::string path;          // <data_dir>/sculpt.db
  std::string journal_mode;  // "wal"
  int synchronous = 0;       // 2 = FULL
  bool foreign_keys = false;
  int schema_version = 0;
};

class SqliteStore final : public SessionStore {
 public:
  // Creates `data_dir` (and its parents) if missing, opens or creates `<data_dir>/sculpt.db`,
  // switches it to WAL, synchronous=FULL, foreign keys on, and creates the schema when
  // absent. Returns null and sets *error (when non-null) to a sentence naming the file on
  // failure: the directory cannot be created, the file is not a SQLite database or belongs
  // to another application, its schema version is newer than kSchemaVersion (written by a
  // newer sculpt-server), or the file system refuses WAL.
  static std::unique_ptr<SqliteStore> open(const std::string& data_dir, std::string* error);

  // Commits everything queued, then closes the connection (which checkpoints the WAL).
  ~SqliteStore() override;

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

  SqliteStore(sqlite3* db, std::string path);

  Status do_create_session(const std::string& id, const std::string& name,
                           const std::string& base_kind, std::string_view base,
                           const KeyHashes& keys) override;
  Status do_list_sessions(std::vector<SessionInfo>* out) override;
  Status do_load_session(const std::string& id, StoredSession* out) override;
  Status do_close_session(const std::string& session_id) override;
  Status do_delete_session(const std::string& session_id) override;
  void do_append_events_async(const std::string& session_id, std::int64_t first_seq,
                              std::vector<std::string> payloads, AppendDone done,
                              std::int64_t fence) override;
  Status do_read_events(const std::string& session_id, std::int64_t after_seq,
                        const EventVisitor& visit) override;
  Status do_put_checkpoint(const std::string& session_id, std::int64_t seq,
                           std::string_view payload, std::int64_t fence) override;
  Status do_latest_checkpoint(const std::string& session_id, std::optional<Checkpoint>* out,
                              std::int64_t max_seq) override;
  Status do_acquire_lease(const std::string& session_id, const std::string& owner,
                          const std::string& address, std::int64_t ttl_ms, Lease* out) override;
  Status do_renew_lease(const std::string& session_id, const std::string& owner, std::int64_t epoch,
                        std::int64_t ttl_ms, Lease* out) override;
  Status do_release_lease(const std::string& session_id, const std::string& owner,
                          std::int64_t epoch) override;
  Status do_read_lease(const std::string& session_id, Lease* out) override;

  // The steps of open() after the connection is made, in order; each failure is a sentence
  // naming the file.
  Status check_application_id();  // refuses a foreign database before writing into it
  Status configure_connection();  // WAL, synchronous=FULL, foreign keys
  Status ensure_schema();         // creates it when absent; refuses a newer or invalid one
  Status prepare_all();           // the cached statements
  // Parts of ensure_schema(), inside its transaction.
  Status read_schema_version(std::optional<int>* version);  // nullopt: no schema yet
  Status create_schema();
  Status migrate(int from_version);  // up to kSchemaVersion

  sqlite3_stmt* stmt(Stmt s);
  Status sqlite_error(const char* what) const;
  Status exec(const char* sql, const char* what);
  // A one-off statement (a pragma, a schema check): steps it once and reads column 0 of the
  // row into *number and/or *text. No row is an error unless `found` is given (set false).
  Status query_value(const char* sql, const char* what, std::int64_t* number, std::string* text,
                     bool* found = nullptr);
  Status in_file(const Status& s) const;  // s with the file's path in front of its message

  // Requires mutex_ held. The session's closed flag, last seq and lease epoch; kNotFound if
  // unknown.
  Status lookup(const std::string& session_id, bool* closed, std::int64_t* last_seq,
                std::int64_t* epoch = nullptr);
  // Require mutex_ held. The session's lease (never held: no row, owner empty, epoch 0) with
  // now_ms = the clock when read; kNotFound if unknown. And its replacement.
  Status read_lease_row(const std::string& session_id, Lease* out);
  Status write_lease_row(const std::string& session_id, const Lease& lease);
  // One batch queued for the writer thread.
  struct PendingAppend {
    std::string session_id;
    std::int64_t first_seq = 0;
    std::vector<std::string> payloads;
    AppendDone done;
    std::int64_t fence = 0;
    Status result;
  };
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
