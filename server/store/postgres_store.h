#pragma once
// PostgresStore: the SessionStore (store/session_store.h) of a cluster of sculpt-server
// replicas (docs/cluster.md, "Store"): `--store postgresql://USER:PASSWORD@HOST:PORT/DB`, a
// libpq connection URI. Every replica opens the same database; the lease on each session's
// row says which replica serves it, and the epoch checked inside every write fences a
// replica that lost it.
//
// Schema (version 1, `kPostgresSchemaVersion`; created when absent):
//
//   schema_version(version integer NOT NULL)                 -- one row: 1
//   sessions(id            text PRIMARY KEY,                 -- [A-Za-z0-9_-]{1,64}
//            name          text NOT NULL,
//            created_at_ms bigint NOT NULL,                  -- the database's clock
//            base          bytea NOT NULL,
//            base_kind     text NOT NULL,
//            closed        boolean NOT NULL,
//            editor_key_hash bytea, viewer_key_hash bytea,  -- KeyHashes; NULL: none
//            last_seq      bigint NOT NULL,                  -- the log's head, max(events.seq)
//            lease_owner   text NOT NULL,                    -- '' never held or released
//            lease_address text NOT NULL,
//            lease_epoch   bigint NOT NULL,                  -- the fencing token
//            lease_expires_at_ms bigint NOT NULL,            -- the database's clock
//            lease_wanted_by     text NOT NULL,              -- a replica that asked for it
//            lease_wanted_at_ms  bigint NOT NULL)            -- when it asked
//   events(session_id text REFERENCES sessions ON DELETE CASCADE, seq bigint, payload bytea,
//          PRIMARY KEY(session_id, seq))
//   checkpoints(session_id text REFERENCES sessions ON DELETE CASCADE, seq bigint,
//               payload bytea, created_at_ms bigint, PRIMARY KEY(session_id, seq))
//
// note: the lease, the log's head and the closed flag are columns of the session's row, so
// that the fence, the seq rule and the closed check of an append are one row lock: an
// append is one statement that updates the row only while lease_epoch is the caller's and
// last_seq is first_seq - 1 and inserts the events only when it did
// (`WITH s AS (UPDATE sessions ... RETURNING id) INSERT INTO events SELECT ... FROM s,
// unnest($4::bytea[])`). A takeover (an UPDATE of the same row) waits for an in-flight
// append's transaction and sees it; an append after the takeover updates nothing and inserts
// nothing: kNotOwner. A schema of a newer version is refused with a sentence saying so; the
// schema is created in one transaction under pg_advisory_xact_lock, so replicas starting at
// once on an empty database do not race.
//
// Durability: PostgreSQL's (`synchronous_commit=on`, the default: a commit returns once its
// WAL is flushed), so an append that reported ok survives a crash of either process and a
// power loss of the database machine. Group commit: one writer thread on its own connection
// commits every batch queued while the previous commit ran in one transaction, pipelined
// (libpq pipeline mode: BEGIN, one append statement per batch, COMMIT, one sync: one round
// trip and one WAL flush for all). A batch that breaks the seq rule or the fence updates
// nothing and so refuses only itself; a statement that fails aborts the transaction and
// the batches are retried one per transaction.
//
// Failures: a lost connection fails the calls in flight with kUnavailable and is made again
// by the next call (connect_timeout 5 s unless the URI sets it; TCP keepalives on), so a
// database restart heals by itself. A COMMIT whose answer was lost may have committed: the
// writer reconnects and reads each batch's seqs back; a batch whose events are there, byte
// for byte, is reported ok, one that is absent kUnavailable, and one whose outcome still
// cannot be learned (the database is still down) kUnavailable, though it may be in the log:
// a session that hears kUnavailable from an append reloads from the store before it
// appends again (never acknowledge what is not known to be committed).
//
// Threading: the writer thread owns its connection; every other call borrows one of a small
// pool (kPoolSize), so reads never wait behind the writer's WAL flush, and lease renewals
// never wait behind appends. An append's `done` runs on the writer thread; a read_events()
// visitor runs with a pool connection held.
//
// Secrets: the URI's password is never in a message, log line or metric: messages name the
// store by SessionStore::redact(), and libpq's own text has any password scrubbed.
//
// Figures (bench/store_bench.cpp; docs/cluster.md, "Store"; the 2-core development VM,
// busy, a server on loopback): a waited one-event append 4.2 ms median against SQLite's
// 3.9 ms on the same disk (one WAL flush each, plus a round trip); 8 sessions appending 4
// events per tick, async, 6.4k events/s in 0.6 commits per tick (SQLite 11.1k).

#include <atomic>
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

namespace sculpt::store {

inline constexpr int kPostgresSchemaVersion = 1;

class PostgresStore final : public SessionStore {
 public:
  static constexpr std::size_t kPoolSize = 4;    // connections for everything but appends
  static constexpr std::size_t kMaxGroup = 256;  // batches in one append transaction

  // Connects to `uri` (postgresql:// or postgres://), checks or creates the schema, and
  // starts the writer. Null with *error (when non-null) set to one sentence naming the
  // redacted URI: a malformed URI, a server that cannot be reached, a refused password, a
  // missing database, a schema of a newer version.
  static std::unique_ptr<PostgresStore> open(const std::string& uri, std::string* error);

  // Commits (or fails) everything queued, then closes the connections.
  ~PostgresStore() override;

  // Append transactions committed so far: concurrent appends share one (group commit).
  std::uint64_t commits() const { return commits_.load(); }

  // The URI with its password masked (SessionStore::redact).
  const std::string& location() const { return location_; }

 private:
  class Connection;  // one libpq connection, made again when lost (postgres_store.cpp)

  PostgresStore(std::string uri, std::string location);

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

  Status ensure_schema(Connection& c);

  // A pool connection for the scope of one call.
  class Borrowed;
  std::unique_ptr<Connection> borrow();
  void give_back(std::unique_ptr<Connection> c);

  struct PendingAppend {
    std::string session_id;
    std::int64_t first_seq = 0;
    std::vector<std::string> payloads;
    AppendDone done;
    std::int64_t fence = 0;
    Status result;
    bool outcome_unknown = false;  // its COMMIT's answer was lost: settle_lost_commit()
  };
  void run_writer();
  // Commits the group in one pipelined transaction and sets every result; on a failed
  // statement, each batch alone; on a lost commit, each batch read back.
  void commit_group(std::span<PendingAppend> group);
  // One pipelined transaction of `group`. True: every result is set (committed, refused,
  // or the database failed). False: nothing committed and the failed statement's batch has
  // its error (the others are to be retried alone), or, with *lost, COMMIT's answer was
  // lost (outcome_unknown marks the batches to read back).
  bool commit_pipelined(std::span<PendingAppend> group, bool* lost);
  void settle_lost_commit(std::span<PendingAppend> group);

  const std::string uri_;                    // with its password: never printed
  const std::string location_;               // redacted
  std::unique_ptr<Connection> writer_conn_;  // the writer thread's alone

  std::mutex pool_mutex_;
  std::condition_variable pool_free_;
  std::vector<std::unique_ptr<Connection>> pool_;  // idle connections
  std::size_t pool_made_ = 0;                      // made so far, <= kPoolSize

  std::atomic<std::uint64_t> commits_{0};

  std::mutex queue_mutex_;  // guards queue_ and stopping_
  std::condition_variable queue_ready_;
  std::vector<PendingAppend> queue_;
  bool stopping_ = false;
  std::thread writer_;  // started last, in open()
};

}  // namespace sculpt::store
