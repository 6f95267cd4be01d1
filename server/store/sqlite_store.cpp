#include "store/sqlite_store.h"

#include <sqlite3.h>

#include <cassert>
#include <chrono>
#include <filesystem>
#include <iterator>
#include <system_error>
#include <utility>

namespace sculpt::store {

namespace {

std::int64_t now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// note: built by append, not `"'" + std::string(id) + "'"`: GCC 12 reports a bogus -Wrestrict
// on the latter at -O2
std::string in_quotes(std::string_view id) {
  std::string out;
  out.reserve(id.size() + 2);
  out.push_back('\'');
  out.append(id);
  out.push_back('\'');
  return out;
}

// note: sqlite3_bind_blob with a null pointer binds SQL NULL, not an empty blob; an empty
// payload (a message with every field unset serializes to zero bytes) must stay a blob.
int bind_blob(sqlite3_stmt* s, int index, std::string_view bytes) {
  if (bytes.empty()) return sqlite3_bind_zeroblob(s, index, 0);
  return sqlite3_bind_blob64(s, index, bytes.data(), bytes.size(), SQLITE_STATIC);
}

int bind_text(sqlite3_stmt* s, int index, std::string_view text) {
  return sqlite3_bind_text64(s, index, text.data(), text.size(), SQLITE_STATIC, SQLITE_UTF8);
}

// note: sqlite3_column_blob returns null for a zero-length blob; call it before _bytes.
std::string_view column_blob(sqlite3_stmt* s, int col) {
  const void* p = sqlite3_column_blob(s, col);
  const int n = sqlite3_column_bytes(s, col);
  if (p == nullptr || n <= 0) return {};
  return {static_cast<const char*>(p), static_cast<std::size_t>(n)};
}

std::string column_text(sqlite3_stmt* s, int col) {
  const unsigned char* p = sqlite3_column_text(s, col);
  const int n = sqlite3_column_bytes(s, col);
  if (p == nullptr || n <= 0) return {};
  return {reinterpret_cast<const char*>(p), static_cast<std::size_t>(n)};
}

// note: the checkpoints table keeps its first name, snapshots (the schema is on disk; a
// rename is a migration), and so do the store's messages about it
constexpr const char* kSchemaSql = R"sql(
CREATE TABLE schema_version(version INTEGER NOT NULL);
CREATE TABLE sessions(
  id            TEXT PRIMARY KEY,
  name          TEXT NOT NULL,
  created_at_ms INTEGER NOT NULL,
  base          BLOB NOT NULL,
  base_kind     TEXT NOT NULL,
  closed        INTEGER NOT NULL DEFAULT 0, editor_key_hash BLOB, viewer_key_hash BLOB);
CREATE TABLE events(
  session_id TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
  seq        INTEGER NOT NULL,
  payload    BLOB NOT NULL,
  PRIMARY KEY(session_id, seq)) WITHOUT ROWID;
CREATE TABLE snapshots(
  session_id    TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
  seq           INTEGER NOT NULL,
  payload       BLOB NOT NULL,
  created_at_ms INTEGER NOT NULL,
  PRIMARY KEY(session_id, seq));
CREATE TABLE leases(
  session_id    TEXT PRIMARY KEY REFERENCES sessions(id) ON DELETE CASCADE,
  owner         TEXT NOT NULL,
  address       TEXT NOT NULL,
  epoch         INTEGER NOT NULL,
  expires_at_ms INTEGER NOT NULL,
  wanted_by     TEXT NOT NULL,
  wanted_at_ms  INTEGER NOT NULL) WITHOUT ROWID;
)sql";

// note: one step per version, applied in order; a step only adds, so the sessions a file
// holds restore exactly as the build that wrote them restored them. A migrated file's schema
// text equals a new file's (kSchemaSql writes the added columns the way ALTER TABLE does)
constexpr const char* kMigrationSql[] = {
    // 1 -> 2: access keys (sessions stored before them have none)
    "ALTER TABLE sessions ADD COLUMN editor_key_hash BLOB;"
    "ALTER TABLE sessions ADD COLUMN viewer_key_hash BLOB;",
    // 2 -> 3: leases (no session has one yet: never held, epoch 0)
    "CREATE TABLE leases(\n"
    "  session_id    TEXT PRIMARY KEY REFERENCES sessions(id) ON DELETE CASCADE,\n"
    "  owner         TEXT NOT NULL,\n"
    "  address       TEXT NOT NULL,\n"
    "  epoch         INTEGER NOT NULL,\n"
    "  expires_at_ms INTEGER NOT NULL,\n"
    "  wanted_by     TEXT NOT NULL,\n"
    "  wanted_at_ms  INTEGER NOT NULL) WITHOUT ROWID;",
};
static_assert(std::size(kMigrationSql) == kSchemaVersion - 1, "one migration per version step");

// A key hash as a column: NULL for none.
int bind_key_hash(sqlite3_stmt* s, int index, std::string_view hash) {
  if (hash.empty()) return sqlite3_bind_null(s, index);
  return sqlite3_bind_blob64(s, index, hash.data(), hash.size(), SQLITE_STATIC);
}

}  // namespace

// The cached statements; prepared once in open(), reset after every use.
enum SqliteStore::Stmt : int {
  kBegin,
  kCommit,
  kRollback,
  kLookup,
  kInsertSession,
  kListSessions,
  kLoadSession,
  kInsertEvent,
  kReadEvents,
  kNewestCheckpointSeq,
  kPutCheckpoint,
  kPruneCheckpoints,
  kLatestCheckpoint,
  kCloseSession,
  kDeleteSession,
  kReadLease,
  kWriteLease,
  kStmtCount,
};

namespace {

// note: the order follows SqliteStore::Stmt.
constexpr const char* kStatementSql[] = {
    "BEGIN IMMEDIATE",
    "COMMIT",
    "ROLLBACK",
    "SELECT closed, (SELECT COALESCE(MAX(seq), 0) FROM events WHERE session_id = ?1), "
    "(SELECT COALESCE(MAX(epoch), 0) FROM leases WHERE session_id = ?1) "
    "FROM sessions WHERE id = ?1",
    "INSERT INTO sessions(id, name, created_at_ms, base, base_kind, closed, editor_key_hash, "
    "viewer_key_hash) VALUES(?1, ?2, ?3, ?4, ?5, 0, ?6, ?7)",
    "SELECT s.id, s.name, s.created_at_ms, s.closed, "
    "(SELECT COALESCE(MAX(e.seq), 0) FROM events e WHERE e.session_id = s.id) "
    "FROM sessions s ORDER BY s.created_at_ms, s.id",
    "SELECT name, created_at_ms, closed, base_kind, base, "
    "(SELECT COALESCE(MAX(seq), 0) FROM events WHERE session_id = ?1), "
    "editor_key_hash, viewer_key_hash FROM sessions WHERE id = ?1",
    "INSERT INTO events(session_id, seq, payload) VALUES(?1, ?2, ?3)",
    "SELECT seq, payload FROM events WHERE session_id = ?1 AND seq > ?2 ORDER BY seq",
    "SELECT MAX(seq) FROM snapshots WHERE session_id = ?1",
    "INSERT OR REPLACE INTO snapshots(session_id, seq, payload, created_at_ms) "
    "VALUES(?1, ?2, ?3, ?4)",
    "DELETE FROM snapshots WHERE session_id = ?1 AND seq NOT IN "
    "(SELECT seq FROM snapshots WHERE session_id = ?1 ORDER BY seq DESC LIMIT ?2)",
    "SELECT seq, payload, created_at_ms FROM snapshots "
    "WHERE session_id = ?1 AND seq <= ?2 ORDER BY seq DESC LIMIT 1",
    "UPDATE sessions SET closed = 1 WHERE id = ?1",
    "DELETE FROM sessions WHERE id = ?1",
    "SELECT COALESCE(l.owner, ''), COALESCE(l.address, ''), COALESCE(l.epoch, 0), "
    "COALESCE(l.expires_at_ms, 0), COALESCE(l.wanted_by, ''), COALESCE(l.wanted_at_ms, 0) "
    "FROM sessions s LEFT JOIN leases l ON l.session_id = s.id WHERE s.id = ?1",
    "INSERT OR REPLACE INTO leases(session_id, owner, address, epoch, expires_at_ms, wanted_by, "
    "wanted_at_ms) VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7)",
};

}  // namespace

// One use of a cached statement: reset and unbound when the scope ends, so the next user
// starts clean and no read transaction stays open.
class SqliteStore::Statement {
 public:
  explicit Statement(sqlite3_stmt* s) : s_(s) {}
  ~Statement() {
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
  }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  sqlite3_stmt* get() const { return s_; }
  operator sqlite3_stmt*() const { return s_; }  // NOLINT: terse sqlite3_* calls

 private:
  sqlite3_stmt* s_;
};

// A write transaction (BEGIN IMMEDIATE: the write lock is taken up front, so no reader can
// make the upgrade fail half-way). Rolled back unless commit() succeeded.
class SqliteStore::Transaction {
 public:
  explicit Transaction(SqliteStore& store) : store_(store) {}
  ~Transaction() {
    if (begun_ && !done_) {
      Statement rb(store_.stmt(kRollback));
      sqlite3_step(rb);
    }
  }
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;

  Status begin() {
    Statement b(store_.stmt(kBegin));
    if (sqlite3_step(b) != SQLITE_DONE) return store_.sqlite_error("begin transaction");
    begun_ = true;
    return Status::ok();
  }
  // note: with synchronous=FULL the WAL is fsynced before COMMIT returns: durability point.
  Status commit() {
    Statement c(store_.stmt(kCommit));
    if (sqlite3_step(c) != SQLITE_DONE) return store_.sqlite_error("commit");
    done_ = true;
    return Status::ok();
  }

 private:
  SqliteStore& store_;
  bool begun_ = false;
  bool done_ = false;
};

namespace {

// Creates `data_dir` (and its parents) when missing; *db_path is the database file in it.
Status make_data_dir(const std::string& data_dir, std::string* db_path) {
  if (data_dir.empty()) return invalid_argument("store: the data directory is empty");
  std::error_code ec;
  std::filesystem::create_directories(data_dir, ec);
  if (ec) {
    return internal_error("store: cannot create data directory '" + data_dir +
                          "': " + ec.message());
  }
  if (!std::filesystem::is_directory(data_dir, ec)) {
    return invalid_argument("store: data directory '" + data_dir + "' is not a directory");
  }
  *db_path = (std::filesystem::path(data_dir) / "sculpt.db").string();
  return Status::ok();
}

// Opens (or creates) the database file read-write.
Status open_connection(const std::string& path, sqlite3** out) {
  // note: NOMUTEX: the store's own mutex serializes every use of the connection
  sqlite3* db = nullptr;
  const int rc = sqlite3_open_v2(
      path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, nullptr);
  if (rc != SQLITE_OK) {
    std::string m =
        "store: cannot open '" + path + "': " + (db ? sqlite3_errmsg(db) : sqlite3_errstr(rc));
    sqlite3_close_v2(db);
    return internal_error(std::move(m));
  }
  sqlite3_extended_result_codes(db, 1);
  // another process (a sqlite3 shell, a checkpoint) may hold the lock briefly
  sqlite3_busy_timeout(db, 5000);
  *out = db;
  return Status::ok();
}

}  // namespace

std::unique_ptr<SqliteStore> SqliteStore::open(const std::string& data_dir, std::string* error) {
  std::string path;
  sqlite3* db = nullptr;
  Status s = make_data_dir(data_dir, &path);
  if (s) s = open_connection(path, &db);
  std::unique_ptr<SqliteStore> store(s ? new SqliteStore(db, path) : nullptr);
  if (s) s = store->check_application_id();
  if (s) s = store->configure_connection();
  if (s) s = store->ensure_schema();
  if (s) s = store->in_file(store->prepare_all());
  if (s) return store;
  if (error) *error = s.message();
  return nullptr;
}

Status SqliteStore::check_application_id() {
  std::int64_t app_id = 0;
  if (auto s = query_value("PRAGMA application_id",
                           "read application_id (is it a SQLite database?)", &app_id, nullptr);
      !s) {
    return in_file(s);
  }
  if (app_id != 0 && app_id != kApplicationId) {
    return internal_error("store: '" + path_ + "' belongs to another application (application_id " +
                          std::to_string(app_id) + "); refusing to use it");
  }
  return Status::ok();
}

// note: WAL + synchronous=FULL: an acknowledged event survives a process kill and a power
// loss; the price is one fsync of the WAL per commit (see the header)
Status SqliteStore::configure_connection() {
  std::string mode;
  if (const Status s = query_value("PRAGMA journal_mode=WAL", "switch to WAL", nullptr, &mode);
      !s || mode != "wal") {
    return internal_error("store: '" + path_ + "': cannot switch to WAL journal mode (got '" +
                          mode + "': " + sqlite3_errmsg(db_) + ")");
  }
  if (auto s = exec("PRAGMA synchronous=FULL", "set synchronous"); !s) return in_file(s);
  if (auto s = exec("PRAGMA foreign_keys=ON", "enable foreign keys"); !s) return in_file(s);
  return Status::ok();
}

Status SqliteStore::ensure_schema() {
  if (auto s = exec("BEGIN IMMEDIATE", "begin schema transaction"); !s) return in_file(s);
  std::optional<int> version;
  Status s = in_file(read_schema_version(&version));
  if (s && !version) {
    s = in_file(create_schema());
  } else if (s && *version > kSchemaVersion) {
    s = internal_error("store: '" + path_ + "' has schema version " + std::to_string(*version) +
                       ", newer than this build supports (" + std::to_string(kSchemaVersion) +
                       "); it was written by a newer sculpt-server: upgrade instead of "
                       "downgrading");
  } else if (s && *version < 1) {
    s = internal_error("store: '" + path_ + "' has an invalid schema version " +
                       std::to_string(*version));
  } else if (s && *version < kSchemaVersion) {
    s = in_file(migrate(*version));
  }
  if (s) s = in_file(exec("COMMIT", "commit the schema"));
  if (!s) exec("ROLLBACK", "rollback");
  return s;
}

Status SqliteStore::read_schema_version(std::optional<int>* version) {
  version->reset();
  bool present = false;
  if (auto s = query_value("SELECT 1 FROM sqlite_master WHERE type = 'table' AND "
                           "name = 'schema_version'",
                           "read the schema", nullptr, nullptr, &present);
      !s || !present) {
    return s;
  }
  std::int64_t v = 0;
  if (auto s = query_value("SELECT MAX(version) FROM schema_version", "read schema_version", &v,
                           nullptr);
      !s) {
    return s;
  }
  *version = static_cast<int>(v);
  return Status::ok();
}

Status SqliteStore::create_schema() {
  if (auto s = exec(kSchemaSql, "create the schema"); !s) return s;
  const std::string init = "INSERT INTO schema_version(version) VALUES(" +
                           std::to_string(kSchemaVersion) +
                           "); PRAGMA application_id = " + std::to_string(kApplicationId) + ";";
  return exec(init.c_str(), "record the schema version");
}

Status SqliteStore::migrate(int from_version) {
  for (int v = from_version; v < kSchemaVersion; ++v)
    if (auto s = exec(kMigrationSql[v - 1], "migrate the schema"); !s) return s;
  return exec(("UPDATE schema_version SET version = " + std::to_string(kSchemaVersion)).c_str(),
              "record the schema version");
}

SqliteStore::SqliteStore(sqlite3* db, std::string path)
    : db_(db), path_(std::move(path)), writer_([this] { run_writer(); }) {}

SqliteStore::~SqliteStore() {
  {
    std::lock_guard lock(queue_mutex_);
    stopping_ = true;
  }
  queue_ready_.notify_one();
  writer_.join();  // commits what is queued first
  for (sqlite3_stmt* s : stmts_) sqlite3_finalize(s);
  // note: the last connection to close checkpoints the WAL into the main file
  sqlite3_close_v2(db_);
}

Status SqliteStore::prepare_all() {
  static_assert(sizeof(kStatementSql) / sizeof(kStatementSql[0]) == kStmtCount,
                "one SQL text per Stmt");
  stmts_.assign(kStmtCount, nullptr);
  for (int i = 0; i < kStmtCount; ++i) {
    if (sqlite3_prepare_v3(db_, kStatementSql[i], -1, SQLITE_PREPARE_PERSISTENT, &stmts_[i],
                           nullptr) != SQLITE_OK) {
      return sqlite_error("prepare statement");
    }
  }
  return Status::ok();
}

sqlite3_stmt* SqliteStore::stmt(Stmt s) {
  assert(s >= 0 && s < kStmtCount && stmts_[s] != nullptr);
  return stmts_[s];
}

Status SqliteStore::sqlite_error(const char* what) const {
  const int code = sqlite3_extended_errcode(db_);
  std::string m = std::string(what) + " failed: " + sqlite3_errmsg(db_) + " (sqlite code " +
                  std::to_string(code) + ")";
  if ((code & 0xff) == SQLITE_FULL) return resource_exhausted("store: disk full: " + m);
  return {StoreCode::kInternal, "store: " + m};
}

Status SqliteStore::exec(const char* sql, const char* what) {
  char* msg = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &msg) != SQLITE_OK) {
    std::string m = std::string(what) + " failed: " + (msg ? msg : sqlite3_errmsg(db_));
    sqlite3_free(msg);
    return {StoreCode::kInternal, m};
  }
  return Status::ok();
}

Status SqliteStore::in_file(const Status& s) const {
  if (s) return s;
  std::string_view m = s.message();
  if (m.starts_with("store: ")) m.remove_prefix(7);
  return {s.code(), "store: '" + path_ + "': " + std::string(m)};
}

Status SqliteStore::query_value(const char* sql, const char* what, std::int64_t* number,
                                std::string* text, bool* found) {
  sqlite3_stmt* raw = nullptr;
  if (sqlite3_prepare_v2(db_, sql, -1, &raw, nullptr) != SQLITE_OK) return sqlite_error(what);
  const int rc = sqlite3_step(raw);
  if (rc == SQLITE_ROW) {
    if (number) *number = sqlite3_column_int64(raw, 0);
    if (text) *text = column_text(raw, 0);
  }
  sqlite3_finalize(raw);
  if (found) *found = rc == SQLITE_ROW;
  if (rc == SQLITE_ROW || (rc == SQLITE_DONE && found)) return Status::ok();
  return sqlite_error(what);
}

Status SqliteStore::lookup(const std::string& session_id, bool* closed, std::int64_t* last_seq,
                           std::int64_t* epoch) {
  Statement s(stmt(kLookup));
  bind_text(s, 1, session_id);
  const int rc = sqlite3_step(s);
  if (rc == SQLITE_DONE) return not_found("store: no session " + in_quotes(session_id));
  if (rc != SQLITE_ROW) return sqlite_error("look up session");
  if (closed) *closed = sqlite3_column_int(s, 0) != 0;
  if (last_seq) *last_seq = sqlite3_column_int64(s, 1);
  if (epoch) *epoch = sqlite3_column_int64(s, 2);
  return Status::ok();
}

namespace {

// A fenced write's check: `fence` 0 passes, else it must be the session's lease epoch.
Status check_fence(std::int64_t fence, std::int64_t epoch, const std::string& what) {
  if (fence == 0 || fence == epoch) return Status::ok();
  return not_owner(what + "the lease epoch is " + std::to_string(epoch) + ", not the fence " +
                   std::to_string(fence) + " (the lease was lost)");
}

}  // namespace

Status SqliteStore::do_create_session(const std::string& id, const std::string& name,
                                      const std::string& base_kind, std::string_view base,
                                      const KeyHashes& keys) {
  std::lock_guard lock(mutex_);
  Transaction tx(*this);
  if (auto s = tx.begin(); !s) return s;
  if (auto s = lookup(id, nullptr, nullptr); s.is_ok()) {
    return already_exists("store: session " + in_quotes(id) + " already exists");
  } else if (s.code() != StoreCode::kNotFound) {
    return s;
  }
  {
    Statement s(stmt(kInsertSession));
    bind_text(s, 1, id);
    bind_text(s, 2, name);
    sqlite3_bind_int64(s, 3, now_ms());
    bind_blob(s, 4, base);
    bind_text(s, 5, base_kind);
    bind_key_hash(s, 6, keys.editor);
    bind_key_hash(s, 7, keys.viewer);
    if (sqlite3_step(s) != SQLITE_DONE) return sqlite_error("insert session");
  }
  return tx.commit();
}

Status SqliteStore::do_list_sessions(std::vector<SessionInfo>* out) {
  std::lock_guard lock(mutex_);
  Statement s(stmt(kListSessions));
  int rc;
  while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
    SessionInfo info;
    info.id = column_text(s, 0);
    info.name = column_text(s, 1);
    info.created_at_ms = sqlite3_column_int64(s, 2);
    info.closed = sqlite3_column_int(s, 3) != 0;
    info.last_seq = sqlite3_column_int64(s, 4);
    out->push_back(std::move(info));
  }
  if (rc != SQLITE_DONE) {
    out->clear();
    return sqlite_error("list sessions");
  }
  return Status::ok();
}

Status SqliteStore::do_load_session(const std::string& id, StoredSession* out) {
  std::lock_guard lock(mutex_);
  Statement s(stmt(kLoadSession));
  bind_text(s, 1, id);
  const int rc = sqlite3_step(s);
  if (rc == SQLITE_DONE) return not_found("store: no session " + in_quotes(id));
  if (rc != SQLITE_ROW) return sqlite_error("load session");
  out->info.id = id;
  out->info.name = column_text(s, 0);
  out->info.created_at_ms = sqlite3_column_int64(s, 1);
  out->info.closed = sqlite3_column_int(s, 2) != 0;
  out->base_kind = column_text(s, 3);
  out->base = std::string(column_blob(s, 4));
  out->info.last_seq = sqlite3_column_int64(s, 5);
  out->keys.editor = std::string(column_blob(s, 6));
  out->keys.viewer = std::string(column_blob(s, 7));
  return Status::ok();
}

void SqliteStore::do_append_events_async(const std::string& session_id, std::int64_t first_seq,
                                         std::vector<std::string> payloads, AppendDone done,
                                         std::int64_t fence) {
  {
    std::lock_guard lock(queue_mutex_);
    queue_.push_back(PendingAppend{session_id, first_seq, std::move(payloads), std::move(done),
                                   fence, Status::ok()});
  }
  queue_ready_.notify_one();
}

// The writer thread. Group commit: everything queued while a commit runs is committed
// together in the next one, so concurrent sessions share one transaction and one fsync,
// and a batch waits at most for the commit running when it arrived and then its own.
void SqliteStore::run_writer() {
  std::vector<PendingAppend> group;
  for (;;) {
    {
      std::unique_lock lock(queue_mutex_);
      queue_ready_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopping, and everything queued is committed
      group.swap(queue_);
    }
    {
      std::lock_guard lock(mutex_);
      commit_group(group);
    }
    for (PendingAppend& p : group) p.done(std::move(p.result));
    group.clear();
  }
}

void SqliteStore::commit_group(std::span<PendingAppend> group) {
  // the common case: every batch is valid, one transaction holds them all
  {
    Transaction tx(*this);
    Status st = tx.begin();
    for (std::size_t i = 0; st && i < group.size(); ++i) st = insert_batch(group[i]);
    if (st) st = tx.commit();
    if (st) {
      ++commits_;
      for (PendingAppend& p : group) p.result = Status::ok();
      return;
    }
    if (group.size() == 1) {
      group[0].result = st;
      return;
    }
  }
  // one of them failed (rolled back above): each batch on its own, so a bad one refuses
  // only itself
  for (PendingAppend& p : group) {
    Transaction tx(*this);
    Status st = tx.begin();
    if (st) st = insert_batch(p);
    if (st) st = tx.commit();
    if (st) ++commits_;
    p.result = st;
  }
}

Status SqliteStore::insert_batch(const PendingAppend& batch) {
  const std::string& session_id = batch.session_id;
  const std::int64_t first_seq = batch.first_seq;
  bool closed = false;
  std::int64_t last = 0;
  std::int64_t epoch = 0;
  if (auto s = lookup(session_id, &closed, &last, &epoch); !s) return s;
  const std::string what = "store: session " + in_quotes(session_id) + ": event seq " +
                           std::to_string(first_seq) + " refused: ";
  if (auto s = check_fence(batch.fence, epoch, what); !s) return s;
  if (closed) return failed_precondition(what + "the session is closed");
  if (first_seq <= last) {
    return already_exists(what + "already stored (last stored seq " + std::to_string(last) + ")");
  }
  if (first_seq != last + 1) {
    return failed_precondition(what + "expected " + std::to_string(last + 1) +
                               " (a gap after last stored seq " + std::to_string(last) + ")");
  }
  for (std::size_t i = 0; i < batch.payloads.size(); ++i) {
    Statement s(stmt(kInsertEvent));
    bind_text(s, 1, session_id);
    sqlite3_bind_int64(s, 2, first_seq + static_cast<std::int64_t>(i));
    bind_blob(s, 3, batch.payloads[i]);
    if (sqlite3_step(s) != SQLITE_DONE) return sqlite_error("insert event");
  }
  return Status::ok();
}

std::uint64_t SqliteStore::commits() const {
  std::lock_guard lock(mutex_);
  return commits_;
}

Status SqliteStore::do_read_events(const std::string& session_id, std::int64_t after_seq,
                                   const EventVisitor& visit) {
  std::lock_guard lock(mutex_);
  if (auto s = lookup(session_id, nullptr, nullptr); !s) return s;
  // note: one statement is one read transaction: the events visited are a consistent view
  Statement s(stmt(kReadEvents));
  bind_text(s, 1, session_id);
  sqlite3_bind_int64(s, 2, after_seq);
  int rc;
  while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
    if (!visit(sqlite3_column_int64(s, 0), column_blob(s, 1))) return Status::ok();
  }
  if (rc != SQLITE_DONE) return sqlite_error("read events");
  return Status::ok();
}

Status SqliteStore::do_put_checkpoint(const std::string& session_id, std::int64_t seq,
                                      std::string_view payload, std::int64_t fence) {
  const std::string what = "store: session " + in_quotes(session_id) + ": snapshot at seq " +
                           std::to_string(seq) + " refused: ";
  std::lock_guard lock(mutex_);
  Transaction tx(*this);
  if (auto s = tx.begin(); !s) return s;
  std::int64_t last = 0;
  std::int64_t epoch = 0;
  if (auto s = lookup(session_id, nullptr, &last, &epoch); !s) return s;
  if (auto s = check_fence(fence, epoch, what); !s) return s;
  if (seq > last) {
    return failed_precondition(what + "beyond the last stored event " + std::to_string(last));
  }
  {
    Statement s(stmt(kNewestCheckpointSeq));
    bind_text(s, 1, session_id);
    if (sqlite3_step(s) != SQLITE_ROW) return sqlite_error("read newest snapshot");
    if (sqlite3_column_type(s, 0) != SQLITE_NULL) {
      const std::int64_t newest = sqlite3_column_int64(s, 0);
      if (seq < newest) {
        return failed_precondition(what + "older than the newest snapshot at seq " +
                                   std::to_string(newest));
      }
    }
  }
  {
    Statement s(stmt(kPutCheckpoint));
    bind_text(s, 1, session_id);
    sqlite3_bind_int64(s, 2, seq);
    bind_blob(s, 3, payload);
    sqlite3_bind_int64(s, 4, now_ms());
    if (sqlite3_step(s) != SQLITE_DONE) return sqlite_error("insert snapshot");
  }
  {
    // keep only the newest kCheckpointsKept
    Statement s(stmt(kPruneCheckpoints));
    bind_text(s, 1, session_id);
    sqlite3_bind_int(s, 2, kCheckpointsKept);
    if (sqlite3_step(s) != SQLITE_DONE) return sqlite_error("prune snapshots");
  }
  return tx.commit();
}

Status SqliteStore::do_latest_checkpoint(const std::string& session_id,
                                         std::optional<Checkpoint>* out, std::int64_t max_seq) {
  std::lock_guard lock(mutex_);
  if (auto s = lookup(session_id, nullptr, nullptr); !s) return s;
  Statement s(stmt(kLatestCheckpoint));
  bind_text(s, 1, session_id);
  sqlite3_bind_int64(s, 2, max_seq);
  const int rc = sqlite3_step(s);
  if (rc == SQLITE_DONE) return Status::ok();
  if (rc != SQLITE_ROW) return sqlite_error("read snapshot");
  Checkpoint snap;
  snap.seq = sqlite3_column_int64(s, 0);
  snap.payload = std::string(column_blob(s, 1));
  snap.created_at_ms = sqlite3_column_int64(s, 2);
  *out = std::move(snap);
  return Status::ok();
}

Status SqliteStore::do_close_session(const std::string& session_id) {
  std::lock_guard lock(mutex_);
  Transaction tx(*this);
  if (auto s = tx.begin(); !s) return s;
  if (auto s = lookup(session_id, nullptr, nullptr); !s) return s;
  {
    Statement s(stmt(kCloseSession));
    bind_text(s, 1, session_id);
    if (sqlite3_step(s) != SQLITE_DONE) return sqlite_error("close session");
  }
  return tx.commit();
}

Status SqliteStore::do_delete_session(const std::string& session_id) {
  std::lock_guard lock(mutex_);
  Transaction tx(*this);
  if (auto s = tx.begin(); !s) return s;
  if (auto s = lookup(session_id, nullptr, nullptr); !s) return s;
  {
    // note: events and checkpoints go with it (ON DELETE CASCADE, foreign_keys=ON)
    Statement s(stmt(kDeleteSession));
    bind_text(s, 1, session_id);
    if (sqlite3_step(s) != SQLITE_DONE) return sqlite_error("delete session");
  }
  return tx.commit();
}

Status SqliteStore::read_lease_row(const std::string& session_id, Lease* out) {
  Statement s(stmt(kReadLease));
  bind_text(s, 1, session_id);
  const int rc = sqlite3_step(s);
  if (rc == SQLITE_DONE) return not_found("store: no session " + in_quotes(session_id));
  if (rc != SQLITE_ROW) return sqlite_error("read lease");
  *out = {};
  out->owner = column_text(s, 0);
  out->address = column_text(s, 1);
  out->epoch = sqlite3_column_int64(s, 2);
  out->expires_at_ms = sqlite3_column_int64(s, 3);
  out->wanted_by = column_text(s, 4);
  out->wanted_at_ms = sqlite3_column_int64(s, 5);
  out->now_ms = now_ms();
  return Status::ok();
}

Status SqliteStore::write_lease_row(const std::string& session_id, const Lease& lease) {
  Statement s(stmt(kWriteLease));
  bind_text(s, 1, session_id);
  bind_text(s, 2, lease.owner);
  bind_text(s, 3, lease.address);
  sqlite3_bind_int64(s, 4, lease.epoch);
  sqlite3_bind_int64(s, 5, lease.expires_at_ms);
  bind_text(s, 6, lease.wanted_by);
  sqlite3_bind_int64(s, 7, lease.wanted_at_ms);
  if (sqlite3_step(s) != SQLITE_DONE) return sqlite_error("write lease");
  return Status::ok();
}

namespace {

// "session 'S' is leased to 'R' at ADDRESS (epoch E)", for kNotOwner messages
std::string holding(const std::string& session_id, const Lease& l) {
  std::string m = "session " + in_quotes(session_id) + " is leased to " + in_quotes(l.owner);
  if (!l.address.empty()) m += " at " + l.address;
  m += " (epoch " + std::to_string(l.epoch) + ")";
  return m;
}

}  // namespace

// note: every lease change is a read-modify-write inside BEGIN IMMEDIATE: the write lock is
// the database file's, so two processes on one file see one order of holdings; the clock is
// read once the lock is held
Status SqliteStore::do_acquire_lease(const std::string& session_id, const std::string& owner,
                                     const std::string& address, std::int64_t ttl_ms, Lease* out) {
  std::lock_guard lock(mutex_);
  Transaction tx(*this);
  if (auto s = tx.begin(); !s) return s;
  Lease lease;
  if (auto s = read_lease_row(session_id, &lease); !s) return s;
  if (lease.held() && lease.owner != owner) {
    // the request is recorded: the holder hands the session over at its next renewal
    lease.wanted_by = owner;
    lease.wanted_at_ms = lease.now_ms;
    if (auto s = write_lease_row(session_id, lease); !s) return s;
    if (auto s = tx.commit(); !s) return s;
    *out = lease;
    return not_owner("store: " + holding(session_id, lease));
  }
  lease.owner = owner;
  lease.address = address;
  lease.epoch += 1;
  lease.expires_at_ms = lease.now_ms + ttl_ms;
  lease.wanted_by.clear();
  lease.wanted_at_ms = 0;
  if (auto s = write_lease_row(session_id, lease); !s) return s;
  if (auto s = tx.commit(); !s) return s;
  *out = lease;
  return Status::ok();
}

Status SqliteStore::do_renew_lease(const std::string& session_id, const std::string& owner,
                                   std::int64_t epoch, std::int64_t ttl_ms, Lease* out) {
  std::lock_guard lock(mutex_);
  Transaction tx(*this);
  if (auto s = tx.begin(); !s) return s;
  Lease lease;
  if (auto s = read_lease_row(session_id, &lease); !s) return s;
  if (lease.owner != owner || lease.epoch != epoch) {
    *out = lease;
    std::string m = "store: session " + in_quotes(session_id) + ": the holding of " +
                    in_quotes(owner) + " at epoch " + std::to_string(epoch) + " has ended";
    if (lease.held()) m += "; " + holding(session_id, lease);
    return not_owner(std::move(m));
  }
  lease.expires_at_ms = lease.now_ms + ttl_ms;
  if (auto s = write_lease_row(session_id, lease); !s) return s;
  if (auto s = tx.commit(); !s) return s;
  *out = lease;
  return Status::ok();
}

// note: a released lease keeps its epoch (the next holding is epoch + 1) and loses its
// owner, so the releaser cannot renew it back
Status SqliteStore::do_release_lease(const std::string& session_id, const std::string& owner,
                                     std::int64_t epoch) {
  std::lock_guard lock(mutex_);
  Transaction tx(*this);
  if (auto s = tx.begin(); !s) return s;
  Lease lease;
  if (auto s = read_lease_row(session_id, &lease); !s) return s;
  if (lease.owner != owner || lease.epoch != epoch) return Status::ok();  // taken over
  lease.owner.clear();
  lease.address.clear();
  lease.expires_at_ms = 0;
  if (auto s = write_lease_row(session_id, lease); !s) return s;
  return tx.commit();
}

Status SqliteStore::do_read_lease(const std::string& session_id, Lease* out) {
  std::lock_guard lock(mutex_);
  return read_lease_row(session_id, out);
}

Status SqliteStore::settings(StoreSettings* out) {
  std::lock_guard lock(mutex_);
  out->path = path_;
  std::int64_t sync = 0, fk = 0, version = 0;
  if (auto s = query_value("PRAGMA journal_mode", "settings query", nullptr, &out->journal_mode);
      !s) {
    return s;
  }
  if (auto s = query_value("PRAGMA synchronous", "settings query", &sync, nullptr); !s) return s;
  if (auto s = query_value("PRAGMA foreign_keys", "settings query", &fk, nullptr); !s) return s;
  if (auto s = query_value("SELECT MAX(version) FROM schema_version", "settings query", &version,
                           nullptr);
      !s) {
    return s;
  }
  out->synchronous = static_cast<int>(sync);
  out->foreign_keys = fk != 0;
  out->schema_version = static_cast<int>(version);
  return Status::ok();
}

}  // namespace sculpt::store
