#include "store/session_store.h"

#include <sqlite3.h>

#include <cassert>
#include <chrono>
#include <filesystem>
#include <future>
#include <system_error>
#include <utility>

namespace sculpt::store {

namespace {

Status invalid_argument(std::string m) { return {StoreCode::kInvalidArgument, std::move(m)}; }
Status not_found(std::string m) { return {StoreCode::kNotFound, std::move(m)}; }
Status already_exists(std::string m) { return {StoreCode::kAlreadyExists, std::move(m)}; }
Status failed_precondition(std::string m) {
  return {StoreCode::kFailedPrecondition, std::move(m)};
}
Status resource_exhausted(std::string m) { return {StoreCode::kResourceExhausted, std::move(m)}; }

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

// Validates a session id for a message; only valid ids are ever echoed back verbatim.
Status check_id(std::string_view id) {
  if (is_valid_id(id)) return Status::ok();
  return invalid_argument("session id must match [A-Za-z0-9_-]{1,64} (got " +
                          std::to_string(id.size()) + " bytes)");
}

Status check_payload(std::string_view what, std::size_t size) {
  if (size <= kMaxPayloadBytes) return Status::ok();
  return resource_exhausted(std::string(what) + " of " + std::to_string(size) +
                            " bytes exceeds the limit of " + std::to_string(kMaxPayloadBytes) +
                            " bytes");
}

// note: sqlite3_bind_blob with a null pointer binds SQL NULL, not an empty blob; an empty
// payload (a StrokeEvent with every field unset serializes to zero bytes) must stay a blob.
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

constexpr const char* kSchemaSql = R"sql(
CREATE TABLE schema_version(version INTEGER NOT NULL);
CREATE TABLE sessions(
  id            TEXT PRIMARY KEY,
  name          TEXT NOT NULL,
  created_at_ms INTEGER NOT NULL,
  base          BLOB NOT NULL,
  base_kind     TEXT NOT NULL,
  closed        INTEGER NOT NULL DEFAULT 0);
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
)sql";

}  // namespace

// The cached statements; prepared once in open(), reset after every use.
enum SessionStore::Stmt : int {
  kBegin,
  kCommit,
  kRollback,
  kLookup,
  kInsertSession,
  kListSessions,
  kLoadSession,
  kInsertEvent,
  kReadEvents,
  kNewestSnapshotSeq,
  kPutSnapshot,
  kPruneSnapshots,
  kLatestSnapshot,
  kCloseSession,
  kDeleteSession,
  kStmtCount,
};

namespace {

// note: the order follows SessionStore::Stmt.
constexpr const char* kStatementSql[] = {
    "BEGIN IMMEDIATE",
    "COMMIT",
    "ROLLBACK",
    "SELECT closed, (SELECT COALESCE(MAX(seq), 0) FROM events WHERE session_id = ?1) "
    "FROM sessions WHERE id = ?1",
    "INSERT INTO sessions(id, name, created_at_ms, base, base_kind, closed) "
    "VALUES(?1, ?2, ?3, ?4, ?5, 0)",
    "SELECT s.id, s.name, s.created_at_ms, s.closed, "
    "(SELECT COALESCE(MAX(e.seq), 0) FROM events e WHERE e.session_id = s.id) "
    "FROM sessions s ORDER BY s.created_at_ms, s.id",
    "SELECT name, created_at_ms, closed, base_kind, base, "
    "(SELECT COALESCE(MAX(seq), 0) FROM events WHERE session_id = ?1) "
    "FROM sessions WHERE id = ?1",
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
};

}  // namespace

// One use of a cached statement: reset and unbound when the scope ends, so the next user
// starts clean and no read transaction stays open.
class SessionStore::Statement {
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
class SessionStore::Transaction {
 public:
  explicit Transaction(SessionStore& store) : store_(store) {}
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
  SessionStore& store_;
  bool begun_ = false;
  bool done_ = false;
};

const char* store_code_name(StoreCode code) {
  switch (code) {
    case StoreCode::kOk: return "OK";
    case StoreCode::kInvalidArgument: return "INVALID_ARGUMENT";
    case StoreCode::kNotFound: return "NOT_FOUND";
    case StoreCode::kAlreadyExists: return "ALREADY_EXISTS";
    case StoreCode::kFailedPrecondition: return "FAILED_PRECONDITION";
    case StoreCode::kResourceExhausted: return "RESOURCE_EXHAUSTED";
    case StoreCode::kInternal: return "INTERNAL";
  }
  return "UNKNOWN";
}

bool is_valid_id(std::string_view id) {
  if (id.empty() || id.size() > kMaxIdLength) return false;
  for (const char c : id) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '_' || c == '-';
    if (!ok) return false;
  }
  return true;
}

std::unique_ptr<SessionStore> SessionStore::open(const std::string& data_dir, std::string* error) {
  auto fail = [&](std::string m) -> std::unique_ptr<SessionStore> {
    if (error) *error = std::move(m);
    return nullptr;
  };
  if (data_dir.empty()) return fail("store: the data directory is empty");

  // create the directory (and parents) if missing
  std::error_code ec;
  std::filesystem::create_directories(data_dir, ec);
  if (ec) return fail("store: cannot create data directory '" + data_dir + "': " + ec.message());
  if (!std::filesystem::is_directory(data_dir, ec)) {
    return fail("store: data directory '" + data_dir + "' is not a directory");
  }
  const std::string path = (std::filesystem::path(data_dir) / "sculpt.db").string();

  // note: NOMUTEX: the store's own mutex serializes every use of the connection
  sqlite3* db = nullptr;
  const int rc = sqlite3_open_v2(path.c_str(), &db,
                                 SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX,
                                 nullptr);
  if (rc != SQLITE_OK) {
    std::string m = "store: cannot open '" + path + "': " +
                    (db ? sqlite3_errmsg(db) : sqlite3_errstr(rc));
    sqlite3_close_v2(db);
    return fail(std::move(m));
  }
  sqlite3_extended_result_codes(db, 1);
  // another process (a sqlite3 shell, a checkpoint) may hold the lock briefly
  sqlite3_busy_timeout(db, 5000);

  std::unique_ptr<SessionStore> store(new SessionStore(db, path));
  auto fail_with = [&](const Status& s) {
    std::string_view m = s.message();
    if (m.starts_with("store: ")) m.remove_prefix(7);
    return fail("store: '" + path + "': " + std::string(m));
  };

  // a foreign database is refused before anything is written into it
  std::int64_t app_id = 0;
  {
    sqlite3_stmt* raw = nullptr;
    int step = SQLITE_ERROR;
    if (sqlite3_prepare_v2(db, "PRAGMA application_id", -1, &raw, nullptr) == SQLITE_OK) {
      step = sqlite3_step(raw);
      if (step == SQLITE_ROW) app_id = sqlite3_column_int64(raw, 0);
    }
    sqlite3_finalize(raw);
    if (step != SQLITE_ROW) {
      return fail_with(store->sqlite_error("read application_id (is it a SQLite database?)"));
    }
  }
  if (app_id != 0 && app_id != kApplicationId) {
    return fail("store: '" + path + "' belongs to another application (application_id " +
                std::to_string(app_id) + "); refusing to use it");
  }

  // note: WAL + synchronous=FULL: an acknowledged event survives a process kill and a power
  // loss; the price is one fsync of the WAL per commit (see the header)
  {
    sqlite3_stmt* raw = nullptr;
    std::string mode;
    if (sqlite3_prepare_v2(db, "PRAGMA journal_mode=WAL", -1, &raw, nullptr) == SQLITE_OK &&
        sqlite3_step(raw) == SQLITE_ROW) {
      mode = column_text(raw, 0);
    }
    sqlite3_finalize(raw);
    if (mode != "wal") {
      return fail("store: '" + path + "': cannot switch to WAL journal mode (got '" + mode +
                  "': " + sqlite3_errmsg(db) + ")");
    }
  }
  if (auto s = store->exec("PRAGMA synchronous=FULL", "set synchronous"); !s) return fail_with(s);
  if (auto s = store->exec("PRAGMA foreign_keys=ON", "enable foreign keys"); !s) return fail_with(s);

  // create the schema if absent; refuse a newer one
  if (auto s = store->exec("BEGIN IMMEDIATE", "begin schema transaction"); !s) return fail_with(s);
  int version = 0;
  bool has_version_table = false;
  {
    sqlite3_stmt* raw = nullptr;
    if (sqlite3_prepare_v2(db,
                           "SELECT 1 FROM sqlite_master WHERE type = 'table' AND "
                           "name = 'schema_version'",
                           -1, &raw, nullptr) != SQLITE_OK) {
      store->exec("ROLLBACK", "rollback");
      return fail_with(store->sqlite_error("read the schema"));
    }
    has_version_table = sqlite3_step(raw) == SQLITE_ROW;
    sqlite3_finalize(raw);
  }
  if (has_version_table) {
    sqlite3_stmt* raw = nullptr;
    int step = SQLITE_ERROR;
    if (sqlite3_prepare_v2(db, "SELECT MAX(version) FROM schema_version", -1, &raw, nullptr) ==
        SQLITE_OK) {
      step = sqlite3_step(raw);
      if (step == SQLITE_ROW) version = sqlite3_column_int(raw, 0);
    }
    sqlite3_finalize(raw);
    if (step != SQLITE_ROW) {
      store->exec("ROLLBACK", "rollback");
      return fail_with(store->sqlite_error("read schema_version"));
    }
    if (version > kSchemaVersion) {
      store->exec("ROLLBACK", "rollback");
      return fail("store: '" + path + "' has schema version " + std::to_string(version) +
                  ", newer than this build supports (" + std::to_string(kSchemaVersion) +
                  "); it was written by a newer sculpt-server: upgrade instead of downgrading");
    }
    if (version < 1) {
      store->exec("ROLLBACK", "rollback");
      return fail("store: '" + path + "' has an invalid schema version " +
                  std::to_string(version));
    }
  } else {
    if (auto s = store->exec(kSchemaSql, "create the schema"); !s) {
      store->exec("ROLLBACK", "rollback");
      return fail_with(s);
    }
    const std::string init = "INSERT INTO schema_version(version) VALUES(" +
                             std::to_string(kSchemaVersion) + "); PRAGMA application_id = " +
                             std::to_string(kApplicationId) + ";";
    if (auto s = store->exec(init.c_str(), "record the schema version"); !s) {
      store->exec("ROLLBACK", "rollback");
      return fail_with(s);
    }
  }
  if (auto s = store->exec("COMMIT", "commit the schema"); !s) return fail_with(s);

  if (auto s = store->prepare_all(); !s) return fail_with(s);
  return store;
}

SessionStore::SessionStore(sqlite3* db, std::string path)
    : db_(db), path_(std::move(path)), writer_([this] { run_writer(); }) {}

SessionStore::~SessionStore() {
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

Status SessionStore::prepare_all() {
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

sqlite3_stmt* SessionStore::stmt(Stmt s) {
  assert(s >= 0 && s < kStmtCount && stmts_[s] != nullptr);
  return stmts_[s];
}

Status SessionStore::sqlite_error(const char* what) const {
  const int code = sqlite3_extended_errcode(db_);
  std::string m = std::string(what) + " failed: " + sqlite3_errmsg(db_) + " (sqlite code " +
                  std::to_string(code) + ")";
  if ((code & 0xff) == SQLITE_FULL) return resource_exhausted("store: disk full: " + m);
  return {StoreCode::kInternal, "store: " + m};
}

Status SessionStore::exec(const char* sql, const char* what) {
  char* msg = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &msg) != SQLITE_OK) {
    std::string m = std::string(what) + " failed: " + (msg ? msg : sqlite3_errmsg(db_));
    sqlite3_free(msg);
    return {StoreCode::kInternal, m};
  }
  return Status::ok();
}

Status SessionStore::lookup(const std::string& session_id, bool* closed, std::int64_t* last_seq) {
  Statement s(stmt(kLookup));
  bind_text(s, 1, session_id);
  const int rc = sqlite3_step(s);
  if (rc == SQLITE_DONE) return not_found("store: no session " + in_quotes(session_id));
  if (rc != SQLITE_ROW) return sqlite_error("look up session");
  if (closed) *closed = sqlite3_column_int(s, 0) != 0;
  if (last_seq) *last_seq = sqlite3_column_int64(s, 1);
  return Status::ok();
}

Status SessionStore::create_session(const std::string& id, const std::string& name,
                                    const std::string& base_kind, std::string_view base) {
  if (auto s = check_id(id); !s) return s;
  if (!is_valid_id(base_kind)) {
    return invalid_argument("store: base kind must match [A-Za-z0-9_-]{1,64}");
  }
  if (name.size() > kMaxNameBytes) {
    return invalid_argument("store: session name of " + std::to_string(name.size()) +
                            " bytes exceeds the limit of " + std::to_string(kMaxNameBytes));
  }
  if (auto s = check_payload("session base", base.size()); !s) return s;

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
    if (sqlite3_step(s) != SQLITE_DONE) return sqlite_error("insert session");
  }
  return tx.commit();
}

Status SessionStore::list_sessions(std::vector<SessionInfo>* out) {
  out->clear();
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

Status SessionStore::load_session(const std::string& id, StoredSession* out) {
  if (auto s = check_id(id); !s) return s;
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
  return Status::ok();
}

Status SessionStore::last_seq(const std::string& session_id, std::int64_t* out) {
  if (auto s = check_id(session_id); !s) return s;
  std::lock_guard lock(mutex_);
  return lookup(session_id, nullptr, out);
}

Status SessionStore::append_event(const std::string& session_id, std::int64_t seq,
                                  std::string_view payload) {
  return append_and_wait(session_id, seq, {std::string(payload)});
}

Status SessionStore::append_events(const std::string& session_id, std::int64_t first_seq,
                                   std::span<const std::string> payloads) {
  return append_and_wait(session_id, first_seq,
                         std::vector<std::string>(payloads.begin(), payloads.end()));
}

Status SessionStore::append_and_wait(const std::string& session_id, std::int64_t first_seq,
                                     std::vector<std::string> payloads) {
  std::promise<Status> promise;
  std::future<Status> result = promise.get_future();
  append_events_async(session_id, first_seq, std::move(payloads),
                      [&promise](Status s) { promise.set_value(std::move(s)); });
  return result.get();
}

void SessionStore::append_events_async(const std::string& session_id, std::int64_t first_seq,
                                       std::vector<std::string> payloads, AppendDone done) {
  // validate up front: a rejected batch writes nothing and never reaches the writer
  Status checked = check_id(session_id);
  for (std::size_t i = 0; checked && i < payloads.size(); ++i)
    checked = check_payload("event payload", payloads[i].size());
  if (checked && first_seq < 1) {
    checked = invalid_argument("store: event seq " + std::to_string(first_seq) +
                               " is not positive (seqs are 1-based)");
  }
  if (!checked) return done(std::move(checked));
  {
    std::lock_guard lock(queue_mutex_);
    queue_.push_back(PendingAppend{session_id, first_seq, std::move(payloads), std::move(done),
                                   Status::ok()});
  }
  queue_ready_.notify_one();
}

// The writer thread. Group commit: everything queued while a commit runs is committed
// together in the next one, so concurrent sessions share one transaction and one fsync,
// and a batch waits at most for the commit running when it arrived and then its own.
void SessionStore::run_writer() {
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

void SessionStore::commit_group(std::span<PendingAppend> group) {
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

Status SessionStore::insert_batch(const PendingAppend& batch) {
  const std::string& session_id = batch.session_id;
  const std::int64_t first_seq = batch.first_seq;
  bool closed = false;
  std::int64_t last = 0;
  if (auto s = lookup(session_id, &closed, &last); !s) return s;
  const std::string what = "store: session " + in_quotes(session_id) + ": event seq " +
                           std::to_string(first_seq) + " refused: ";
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

std::uint64_t SessionStore::commits() const {
  std::lock_guard lock(mutex_);
  return commits_;
}

Status SessionStore::read_events(const std::string& session_id, std::int64_t after_seq,
                                 const EventVisitor& visit) {
  if (auto s = check_id(session_id); !s) return s;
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

Status SessionStore::read_events(const std::string& session_id, std::int64_t after_seq,
                                 std::vector<StoredEvent>* out) {
  out->clear();
  Status st = read_events(session_id, after_seq, [&](std::int64_t seq, std::string_view payload) {
    out->push_back({seq, std::string(payload)});
    return true;
  });
  if (!st) out->clear();
  return st;
}

Status SessionStore::put_snapshot(const std::string& session_id, std::int64_t seq,
                                  std::string_view payload) {
  if (auto s = check_id(session_id); !s) return s;
  if (auto s = check_payload("snapshot", payload.size()); !s) return s;
  const std::string what = "store: session " + in_quotes(session_id) + ": snapshot at seq " +
                           std::to_string(seq) + " refused: ";
  if (seq < 0) return invalid_argument(what + "the seq is negative");

  std::lock_guard lock(mutex_);
  Transaction tx(*this);
  if (auto s = tx.begin(); !s) return s;
  std::int64_t last = 0;
  if (auto s = lookup(session_id, nullptr, &last); !s) return s;
  if (seq > last) {
    return failed_precondition(what + "beyond the last stored event " + std::to_string(last));
  }
  {
    Statement s(stmt(kNewestSnapshotSeq));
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
    Statement s(stmt(kPutSnapshot));
    bind_text(s, 1, session_id);
    sqlite3_bind_int64(s, 2, seq);
    bind_blob(s, 3, payload);
    sqlite3_bind_int64(s, 4, now_ms());
    if (sqlite3_step(s) != SQLITE_DONE) return sqlite_error("insert snapshot");
  }
  {
    // keep only the newest kSnapshotsKept
    Statement s(stmt(kPruneSnapshots));
    bind_text(s, 1, session_id);
    sqlite3_bind_int(s, 2, kSnapshotsKept);
    if (sqlite3_step(s) != SQLITE_DONE) return sqlite_error("prune snapshots");
  }
  return tx.commit();
}

Status SessionStore::latest_snapshot(const std::string& session_id, std::optional<Snapshot>* out,
                                     std::int64_t max_seq) {
  out->reset();
  if (auto s = check_id(session_id); !s) return s;
  std::lock_guard lock(mutex_);
  if (auto s = lookup(session_id, nullptr, nullptr); !s) return s;
  Statement s(stmt(kLatestSnapshot));
  bind_text(s, 1, session_id);
  sqlite3_bind_int64(s, 2, max_seq);
  const int rc = sqlite3_step(s);
  if (rc == SQLITE_DONE) return Status::ok();
  if (rc != SQLITE_ROW) return sqlite_error("read snapshot");
  Snapshot snap;
  snap.seq = sqlite3_column_int64(s, 0);
  snap.payload = std::string(column_blob(s, 1));
  snap.created_at_ms = sqlite3_column_int64(s, 2);
  *out = std::move(snap);
  return Status::ok();
}

Status SessionStore::close_session(const std::string& session_id) {
  if (auto s = check_id(session_id); !s) return s;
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

Status SessionStore::delete_session(const std::string& session_id) {
  if (auto s = check_id(session_id); !s) return s;
  std::lock_guard lock(mutex_);
  Transaction tx(*this);
  if (auto s = tx.begin(); !s) return s;
  if (auto s = lookup(session_id, nullptr, nullptr); !s) return s;
  {
    // note: events and snapshots go with it (ON DELETE CASCADE, foreign_keys=ON)
    Statement s(stmt(kDeleteSession));
    bind_text(s, 1, session_id);
    if (sqlite3_step(s) != SQLITE_DONE) return sqlite_error("delete session");
  }
  return tx.commit();
}

Status SessionStore::settings(StoreSettings* out) {
  std::lock_guard lock(mutex_);
  out->path = path_;
  auto query = [&](const char* sql, std::string* text, std::int64_t* number) -> Status {
    sqlite3_stmt* raw = nullptr;
    if (sqlite3_prepare_v2(db_, sql, -1, &raw, nullptr) != SQLITE_OK) {
      return sqlite_error("prepare settings query");
    }
    const int rc = sqlite3_step(raw);
    if (rc == SQLITE_ROW) {
      if (text) *text = column_text(raw, 0);
      if (number) *number = sqlite3_column_int64(raw, 0);
    }
    sqlite3_finalize(raw);
    if (rc != SQLITE_ROW) return sqlite_error("settings query");
    return Status::ok();
  };
  std::int64_t sync = 0, fk = 0, version = 0;
  if (auto s = query("PRAGMA journal_mode", &out->journal_mode, nullptr); !s) return s;
  if (auto s = query("PRAGMA synchronous", nullptr, &sync); !s) return s;
  if (auto s = query("PRAGMA foreign_keys", nullptr, &fk); !s) return s;
  if (auto s = query("SELECT MAX(version) FROM schema_version", nullptr, &version); !s) return s;
  out->synchronous = static_cast<int>(sync);
  out->foreign_keys = fk != 0;
  out->schema_version = static_cast<int>(version);
  return Status::ok();
}

}  // namespace sculpt::store
