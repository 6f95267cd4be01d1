#include "store/postgres_store.h"

#include <endian.h>
#include <libpq-fe.h>

#include <cstring>
#include <utility>

namespace sculpt::store {

namespace {

// The database's clock, Unix epoch ms. note: clock_timestamp(), not now(): a statement that
// waited for a row lock reads the clock after the wait, when it decides
constexpr const char* kNowMs = "(extract(epoch from clock_timestamp()) * 1000)::bigint";

// note: one transaction, under an advisory lock: replicas starting at once on an empty
// database serialize here and the later ones find the schema made
constexpr std::int64_t kSchemaLockKey = 0x53434C50;  // "SCLP"

constexpr const char* kSchemaSql = R"sql(
CREATE TABLE schema_version(version integer NOT NULL);
CREATE TABLE sessions(
  id                  text PRIMARY KEY,
  name                text NOT NULL,
  created_at_ms       bigint NOT NULL,
  base                bytea NOT NULL,
  base_kind           text NOT NULL,
  closed              boolean NOT NULL DEFAULT false,
  editor_key_hash     bytea,
  viewer_key_hash     bytea,
  last_seq            bigint NOT NULL DEFAULT 0,
  lease_owner         text NOT NULL DEFAULT '',
  lease_address       text NOT NULL DEFAULT '',
  lease_epoch         bigint NOT NULL DEFAULT 0,
  lease_expires_at_ms bigint NOT NULL DEFAULT 0,
  lease_wanted_by     text NOT NULL DEFAULT '',
  lease_wanted_at_ms  bigint NOT NULL DEFAULT 0);
CREATE TABLE events(
  session_id text NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
  seq        bigint NOT NULL,
  payload    bytea NOT NULL,
  PRIMARY KEY(session_id, seq));
CREATE TABLE checkpoints(
  session_id    text NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
  seq           bigint NOT NULL,
  payload       bytea NOT NULL,
  created_at_ms bigint NOT NULL,
  PRIMARY KEY(session_id, seq));
INSERT INTO schema_version(version) VALUES(1);
)sql";

// note: the fenced append, one statement (see the header): the row update is the fence, the
// seq rule and the closed check under one row lock; the insert runs only for the row it
// returned. The last line reports whether it passed, with the row as this statement's
// snapshot saw it, to name a refusal.
constexpr const char* kAppendSql = R"sql(
WITH s AS (
  UPDATE sessions SET last_seq = last_seq + cardinality($4::bytea[])
  WHERE id = $1 AND NOT closed AND last_seq = $3 - 1 AND ($2 = 0 OR lease_epoch = $2)
  RETURNING id),
i AS (
  INSERT INTO events(session_id, seq, payload)
  SELECT s.id, $3 - 1 + u.o, u.p FROM s, unnest($4::bytea[]) WITH ORDINALITY AS u(p, o))
SELECT (SELECT count(*) FROM s), x.closed, x.last_seq, x.lease_epoch
FROM (SELECT 1) AS one LEFT JOIN sessions x ON x.id = $1
)sql";

constexpr unsigned kText = 25, kInt8 = 20, kBytea = 17, kByteaArray = 1001;  // type oids

// Statement parameters, all sent in binary format (bytes exactly, no escaping).
class Params {
 public:
  Params& text(std::string_view v) { return add(kText, std::string(v)); }
  Params& bytes(std::string_view v) { return add(kBytea, std::string(v)); }
  Params& null_or_bytes(std::string_view v) {
    if (!v.empty()) return bytes(v);
    add(kBytea, {});
    values_.back().reset();
    return *this;
  }
  Params& int8(std::int64_t v) {
    const std::uint64_t be = htobe64(static_cast<std::uint64_t>(v));
    return add(kInt8, std::string(reinterpret_cast<const char*>(&be), sizeof be));
  }
  // A one-dimensional bytea[] in PostgreSQL's binary array format.
  Params& bytea_array(const std::vector<std::string>& items) {
    std::string a;
    const auto put32 = [&a](std::uint32_t v) {
      const std::uint32_t be = htobe32(v);
      a.append(reinterpret_cast<const char*>(&be), sizeof be);
    };
    put32(items.empty() ? 0 : 1);  // dimensions
    put32(0);                      // no NULLs
    put32(kBytea);
    if (!items.empty()) {
      put32(static_cast<std::uint32_t>(items.size()));
      put32(1);  // lower bound
    }
    for (const std::string& item : items) {
      put32(static_cast<std::uint32_t>(item.size()));
      a += item;
    }
    return add(kByteaArray, std::move(a));
  }

  int size() const { return static_cast<int>(values_.size()); }
  const unsigned* types() const { return types_.data(); }
  const char* const* values() {
    ptrs_.clear();
    for (const auto& v : values_) ptrs_.push_back(v ? v->data() : nullptr);
    return ptrs_.data();
  }
  const int* lengths() {
    lengths_.clear();
    for (const auto& v : values_) lengths_.push_back(v ? static_cast<int>(v->size()) : 0);
    return lengths_.data();
  }
  const int* formats() {
    formats_.assign(values_.size(), 1);
    return formats_.data();
  }

 private:
  Params& add(unsigned type, std::string v) {
    types_.push_back(type);
    values_.emplace_back(std::move(v));
    return *this;
  }
  std::vector<unsigned> types_;
  std::vector<std::optional<std::string>> values_;
  std::vector<const char*> ptrs_;
  std::vector<int> lengths_;
  std::vector<int> formats_;
};

// A PGresult, cleared when the scope ends; columns read in binary format.
class Result {
 public:
  Result() = default;
  explicit Result(PGresult* r) : r_(r) {}
  ~Result() { PQclear(r_); }
  Result(Result&& o) noexcept : r_(std::exchange(o.r_, nullptr)) {}
  Result& operator=(Result&& o) noexcept {
    std::swap(r_, o.r_);
    return *this;
  }
  PGresult* get() const { return r_; }
  ExecStatusType status() const { return PQresultStatus(r_); }
  int rows() const { return PQntuples(r_); }
  bool null(int row, int col) const { return PQgetisnull(r_, row, col) != 0; }
  std::string_view bytes(int row, int col) const {
    return {PQgetvalue(r_, row, col), static_cast<std::size_t>(PQgetlength(r_, row, col))};
  }
  std::int64_t int8(int row, int col) const {
    const std::string_view b = bytes(row, col);
    if (b.size() == 8) {
      std::uint64_t be;
      std::memcpy(&be, b.data(), 8);
      return static_cast<std::int64_t>(be64toh(be));
    }
    if (b.size() == 4) {
      std::uint32_t be;
      std::memcpy(&be, b.data(), 4);
      return static_cast<std::int32_t>(be32toh(be));
    }
    return 0;
  }
  bool boolean(int row, int col) const { return !bytes(row, col).empty() && bytes(row, col)[0]; }
  std::int64_t affected() const { return std::atoll(PQcmdTuples(r_)); }

 private:
  PGresult* r_ = nullptr;
};

// The raw password substrings of a URI (user info and password=), for scrubbing.
std::vector<std::string> raw_passwords(const std::string& uri) {
  std::vector<std::string> out;
  const std::string redacted = SessionStore::redact(uri);
  // the parts redact() masked: walk both strings to find what "***" stands for
  std::size_t i = 0, j = 0;
  while (i < uri.size() && j < redacted.size()) {
    if (uri[i] == redacted[j]) {
      ++i;
      ++j;
      continue;
    }
    // redacted[j..j+3) is "***"; the original runs until the next common character
    const char next = j + 3 < redacted.size() ? redacted[j + 3] : '\0';
    std::size_t end = next ? uri.find(next, i) : uri.size();
    if (end == std::string::npos) end = uri.size();
    out.push_back(uri.substr(i, end - i));
    i = end;
    j += 3;
  }
  return out;
}

// `message` with every form of the URI's password replaced by "***".
std::string scrub(std::string message, const std::string& uri) {
  std::vector<std::string> secrets = raw_passwords(uri);
  if (PQconninfoOption* opts = PQconninfoParse(uri.c_str(), nullptr)) {
    for (PQconninfoOption* o = opts; o->keyword; ++o)
      if (std::strcmp(o->keyword, "password") == 0 && o->val && *o->val) secrets.push_back(o->val);
    PQconninfoFree(opts);
  }
  for (const std::string& s : secrets) {
    if (s.empty()) continue;
    for (std::size_t p = message.find(s); p != std::string::npos; p = message.find(s, p + 3))
      message.replace(p, s.size(), "***");
  }
  return message;
}

// libpq's message as one line: its lines joined, "FATAL:  " dropped, trailing space cut.
std::string one_line(std::string_view m) {
  std::string out;
  for (std::size_t start = 0; start < m.size();) {
    std::size_t end = m.find('\n', start);
    if (end == std::string_view::npos) end = m.size();
    std::string_view line = m.substr(start, end - start);
    while (!line.empty() && (line.front() == ' ' || line.front() == '\t')) line.remove_prefix(1);
    while (!line.empty() && (line.back() == ' ' || line.back() == '\r')) line.remove_suffix(1);
    if (!line.empty()) {
      if (!out.empty()) out += out.back() == ':' || out.back() == '.' ? " " : "; ";
      out += line;
    }
    start = end + 1;
  }
  for (std::size_t p; (p = out.find("FATAL:  ")) != std::string::npos;) out.erase(p, 8);
  return out;
}

bool is_connection_sqlstate(std::string_view state) {
  // 08: connection exceptions; 57P0x: the server is shutting down or starting; 53300: too
  // many connections; 40001/40P01: serialization failure, deadlock (the call may be retried)
  return state.starts_with("08") || state.starts_with("57P") || state == "53300" ||
         state == "40001" || state == "40P01";
}

// note: appended, not `"'" + id + "'"`: GCC 12 reports a bogus -Wrestrict on that at -O2
std::string in_quotes(std::string_view id) {
  std::string out;
  out.reserve(id.size() + 2);
  out.push_back('\'');
  out.append(id);
  out.push_back('\'');
  return out;
}

// "session 'S' is leased to 'R' at ADDRESS (epoch E)", for kNotOwner messages
std::string holding(const std::string& session_id, const Lease& l) {
  std::string m = "session " + in_quotes(session_id) + " is leased to " + in_quotes(l.owner);
  if (!l.address.empty()) m += " at " + l.address;
  m += " (epoch " + std::to_string(l.epoch) + ")";
  return m;
}

}  // namespace

// One libpq connection, used by one thread at a time; made (again) by ensure().
class PostgresStore::Connection {
 public:
  Connection(const std::string& uri, const std::string& location)
      : uri_(uri), location_(location) {}
  ~Connection() { drop(); }
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  // Connected, connecting when there is no connection or the server closed it (a restart
  // ends idle connections: noticed here, before a statement is lost on one).
  Status ensure() {
    if (pg_ && PQstatus(pg_) == CONNECTION_OK && PQconsumeInput(pg_) == 1 &&
        PQstatus(pg_) == CONNECTION_OK) {
      return Status::ok();
    }
    drop();
    // note: keywords before dbname are defaults the URI may override (libpq's rule)
    const char* keys[] = {
        "connect_timeout",  "keepalives",       "keepalives_idle", "keepalives_interval",
        "keepalives_count", "application_name", "dbname",          nullptr};
    const char* values[] = {"5", "1", "5", "2", "3", "sculpt-server", uri_.c_str(), nullptr};
    pg_ = PQconnectdbParams(keys, values, 1);
    if (pg_ && PQstatus(pg_) == CONNECTION_OK) return Status::ok();
    const std::string why = pg_ ? one_line(PQerrorMessage(pg_)) : "out of memory";
    drop();
    return unavailable("store: cannot connect to " + location_ + ": " + scrub(why, uri_));
  }
  void drop() {
    if (pg_) PQfinish(pg_);
    pg_ = nullptr;
  }
  PGconn* get() const { return pg_; }

  // A failure of `what` on this connection: kUnavailable when the connection is lost or
  // the server cannot serve now, else kInternal; libpq's text scrubbed.
  Status failure(const char* what, const PGresult* r) {
    const char* state = r ? PQresultErrorField(r, PG_DIAG_SQLSTATE) : nullptr;
    const std::string text = one_line(r && *PQresultErrorMessage(r) ? PQresultErrorMessage(r)
                                      : pg_                         ? PQerrorMessage(pg_)
                                                                    : "no connection");
    std::string m = "store: " + location_ + ": " + what + " failed: " + scrub(text, uri_);
    const bool lost = !pg_ || PQstatus(pg_) != CONNECTION_OK;
    if (lost) drop();
    if (lost || (state && is_connection_sqlstate(state))) return unavailable(std::move(m));
    if (state && std::string_view(state) == "53100") return resource_exhausted(std::move(m));
    return internal_error(std::move(m));
  }

  // Runs one statement; `expect` is the status a success has. *sqlstate (when given) is
  // the error's code.
  Status exec(const char* sql, Params& p, Result* out, const char* what,
              ExecStatusType expect = PGRES_TUPLES_OK, std::string* sqlstate = nullptr) {
    if (auto s = ensure(); !s) return s;
    Result r(PQexecParams(pg_, sql, p.size(), p.types(), p.values(), p.lengths(), p.formats(), 1));
    if (r.get() && r.status() == expect) {
      *out = std::move(r);
      return Status::ok();
    }
    if (sqlstate && r.get()) {
      const char* state = PQresultErrorField(r.get(), PG_DIAG_SQLSTATE);
      *sqlstate = state ? state : "";
    }
    return failure(what, r.get());
  }
  Status command(const char* sql, const char* what) {
    Params none;
    Result r;
    return exec(sql, none, &r, what, PGRES_COMMAND_OK);
  }

 private:
  const std::string& uri_;
  const std::string& location_;
  PGconn* pg_ = nullptr;
};

// A pool connection for one call, given back when the scope ends.
class PostgresStore::Borrowed {
 public:
  explicit Borrowed(PostgresStore& store) : store_(store), c_(store.borrow()) {}
  ~Borrowed() { store_.give_back(std::move(c_)); }
  Borrowed(const Borrowed&) = delete;
  Borrowed& operator=(const Borrowed&) = delete;
  Connection* operator->() const { return c_.get(); }
  Connection& operator*() const { return *c_; }

 private:
  PostgresStore& store_;
  std::unique_ptr<Connection> c_;
};

std::unique_ptr<PostgresStore> PostgresStore::open(const std::string& uri, std::string* error) {
  const std::string location = redact(uri);
  const auto fail = [&](std::string m) -> std::unique_ptr<PostgresStore> {
    if (error) *error = std::move(m);
    return nullptr;
  };
  char* parse_error = nullptr;
  PQconninfoOption* opts = PQconninfoParse(uri.c_str(), &parse_error);
  if (!opts) {
    std::string why = parse_error ? one_line(parse_error) : "out of memory";
    PQfreemem(parse_error);
    return fail("store: the PostgreSQL URI " + location + " is malformed: " + scrub(why, uri));
  }
  PQconninfoFree(opts);
  std::unique_ptr<PostgresStore> store(new PostgresStore(uri, location));
  {
    Borrowed c(*store);
    if (auto s = c->ensure(); !s) return fail(s.message());
    if (auto s = store->ensure_schema(*c); !s) return fail(s.message());
  }
  store->writer_ = std::thread([s = store.get()] { s->run_writer(); });
  return store;
}

PostgresStore::PostgresStore(std::string uri, std::string location)
    : uri_(std::move(uri)),
      location_(std::move(location)),
      writer_conn_(std::make_unique<Connection>(uri_, location_)) {}

PostgresStore::~PostgresStore() {
  if (writer_.joinable()) {
    {
      std::lock_guard lock(queue_mutex_);
      stopping_ = true;
    }
    queue_ready_.notify_one();
    writer_.join();  // commits (or fails) what is queued first
  }
}

Status PostgresStore::ensure_schema(Connection& c) {
  const auto in_tx = [&]() -> Status {
    Params lock;
    lock.int8(kSchemaLockKey);
    Result r;
    if (auto s = c.exec("SELECT pg_advisory_xact_lock($1)", lock, &r, "lock the schema"); !s)
      return s;
    Params none;
    if (auto s =
            c.exec("SELECT to_regclass('schema_version') IS NOT NULL", none, &r, "read the schema");
        !s) {
      return s;
    }
    if (!r.boolean(0, 0)) {
      Result created(PQexec(c.get(), kSchemaSql));
      if (created.status() != PGRES_COMMAND_OK)
        return c.failure("create the schema", created.get());
      return Status::ok();
    }
    if (auto s = c.exec("SELECT COALESCE(MAX(version), 0) FROM schema_version", none, &r,
                        "read schema_version");
        !s) {
      return s;
    }
    const std::int64_t version = r.int8(0, 0);
    if (version > kPostgresSchemaVersion) {
      return internal_error("store: " + location_ + " has schema version " +
                            std::to_string(version) + ", newer than this build supports (" +
                            std::to_string(kPostgresSchemaVersion) +
                            "); it was written by a newer sculpt-server: upgrade instead of "
                            "downgrading");
    }
    if (version < 1) {
      return internal_error("store: " + location_ + " has an invalid schema version " +
                            std::to_string(version));
    }
    return Status::ok();
  };
  if (auto s = c.command("BEGIN", "begin the schema transaction"); !s) return s;
  Status s = in_tx();
  if (s) s = c.command("COMMIT", "commit the schema");
  if (!s && c.get()) c.command("ROLLBACK", "roll back the schema");
  return s;
}

std::unique_ptr<PostgresStore::Connection> PostgresStore::borrow() {
  std::unique_lock lock(pool_mutex_);
  pool_free_.wait(lock, [&] { return !pool_.empty() || pool_made_ < kPoolSize; });
  if (!pool_.empty()) {
    auto c = std::move(pool_.back());
    pool_.pop_back();
    return c;
  }
  ++pool_made_;
  return std::make_unique<Connection>(uri_, location_);
}

void PostgresStore::give_back(std::unique_ptr<Connection> c) {
  {
    std::lock_guard lock(pool_mutex_);
    pool_.push_back(std::move(c));
  }
  pool_free_.notify_one();
}

// --- sessions

Status PostgresStore::do_create_session(const std::string& id, const std::string& name,
                                        const std::string& base_kind, std::string_view base,
                                        const KeyHashes& keys) {
  static const std::string sql =
      std::string(
          "INSERT INTO sessions(id, name, created_at_ms, base, base_kind, "
          "editor_key_hash, viewer_key_hash) VALUES($1, $2, ") +
      kNowMs + ", $3, $4, $5, $6) ON CONFLICT (id) DO NOTHING";
  Params p;
  p.text(id)
      .text(name)
      .bytes(base)
      .text(base_kind)
      .null_or_bytes(keys.editor)
      .null_or_bytes(keys.viewer);
  Borrowed c(*this);
  Result r;
  if (auto s = c->exec(sql.c_str(), p, &r, "insert session", PGRES_COMMAND_OK); !s) return s;
  if (r.affected() == 0)
    return already_exists("store: session " + in_quotes(id) + " already exists");
  return Status::ok();
}

Status PostgresStore::do_list_sessions(std::vector<SessionInfo>* out) {
  static constexpr const char* kSql =
      "SELECT id, name, created_at_ms, closed, last_seq FROM sessions ORDER BY created_at_ms, id";
  Params none;
  Borrowed c(*this);
  Result r;
  Status s = c->exec(kSql, none, &r, "list sessions");
  // a read is safe to repeat: once more on a fresh connection
  if (!s && s.code() == StoreCode::kUnavailable) s = c->exec(kSql, none, &r, "list sessions");
  if (!s) return s;
  for (int i = 0; i < r.rows(); ++i) {
    SessionInfo info;
    info.id = std::string(r.bytes(i, 0));
    info.name = std::string(r.bytes(i, 1));
    info.created_at_ms = r.int8(i, 2);
    info.closed = r.boolean(i, 3);
    info.last_seq = r.int8(i, 4);
    out->push_back(std::move(info));
  }
  return Status::ok();
}

Status PostgresStore::do_load_session(const std::string& id, StoredSession* out) {
  Params p;
  p.text(id);
  Borrowed c(*this);
  Result r;
  if (auto s = c->exec("SELECT name, created_at_ms, closed, base_kind, base, last_seq, "
                       "editor_key_hash, viewer_key_hash FROM sessions WHERE id = $1",
                       p, &r, "load session");
      !s) {
    return s;
  }
  if (r.rows() == 0) return not_found("store: no session " + in_quotes(id));
  out->info.id = id;
  out->info.name = std::string(r.bytes(0, 0));
  out->info.created_at_ms = r.int8(0, 1);
  out->info.closed = r.boolean(0, 2);
  out->base_kind = std::string(r.bytes(0, 3));
  out->base = std::string(r.bytes(0, 4));
  out->info.last_seq = r.int8(0, 5);
  out->keys.editor = r.null(0, 6) ? std::string() : std::string(r.bytes(0, 6));
  out->keys.viewer = r.null(0, 7) ? std::string() : std::string(r.bytes(0, 7));
  return Status::ok();
}

Status PostgresStore::do_close_session(const std::string& session_id) {
  Params p;
  p.text(session_id);
  Borrowed c(*this);
  Result r;
  if (auto s = c->exec("UPDATE sessions SET closed = true WHERE id = $1", p, &r, "close session",
                       PGRES_COMMAND_OK);
      !s) {
    return s;
  }
  if (r.affected() == 0) return not_found("store: no session " + in_quotes(session_id));
  return Status::ok();
}

Status PostgresStore::do_delete_session(const std::string& session_id) {
  Params p;
  p.text(session_id);
  Borrowed c(*this);
  Result r;
  // note: events and checkpoints go with it (ON DELETE CASCADE)
  if (auto s =
          c->exec("DELETE FROM sessions WHERE id = $1", p, &r, "delete session", PGRES_COMMAND_OK);
      !s) {
    return s;
  }
  if (r.affected() == 0) return not_found("store: no session " + in_quotes(session_id));
  return Status::ok();
}

Status PostgresStore::do_read_events(const std::string& session_id, std::int64_t after_seq,
                                     const EventVisitor& visit) {
  // note: one statement is one snapshot: the events visited are a consistent view; rows
  // arrive one at a time (single-row mode), so a long log is never held in memory whole
  static constexpr const char* kSql =
      "SELECT e.seq, e.payload FROM sessions s LEFT JOIN events e "
      "ON e.session_id = s.id AND e.seq > $2 WHERE s.id = $1 ORDER BY e.seq";
  Borrowed c(*this);
  for (int attempt = 0;; ++attempt) {
    if (auto s = c->ensure(); !s) return s;
    Params p;
    p.text(session_id).int8(after_seq);
    PGconn* pg = c->get();
    if (!PQsendQueryParams(pg, kSql, p.size(), p.types(), p.values(), p.lengths(), p.formats(),
                           1)) {
      Status s = c->failure("read events", nullptr);
      if (attempt == 0 && s.code() == StoreCode::kUnavailable) continue;
      return s;
    }
    PQsetSingleRowMode(pg);
    bool found = false, visiting = true, visited = false;
    Status st;
    while (PGresult* raw = PQgetResult(pg)) {
      Result r(raw);
      if (r.status() == PGRES_SINGLE_TUPLE) {
        found = true;
        if (visiting && !r.null(0, 0)) {
          visited = true;
          visiting = visit(r.int8(0, 0), r.bytes(0, 1));
        }
      } else if (r.status() != PGRES_TUPLES_OK && st) {
        st = c->failure("read events", r.get());
        if (!c->get()) break;
      }
    }
    if (!st && attempt == 0 && !visited && st.code() == StoreCode::kUnavailable) continue;
    if (!st) return st;
    if (!found) return not_found("store: no session " + in_quotes(session_id));
    return Status::ok();
  }
}

// --- checkpoints

Status PostgresStore::do_put_checkpoint(const std::string& session_id, std::int64_t seq,
                                        std::string_view payload, std::int64_t fence) {
  static const std::string insert =
      std::string(
          "INSERT INTO checkpoints(session_id, seq, payload, created_at_ms) "
          "VALUES($1, $2, $3, ") +
      kNowMs +
      ") ON CONFLICT (session_id, seq) DO UPDATE SET payload = EXCLUDED.payload, "
      "created_at_ms = EXCLUDED.created_at_ms";
  const std::string what = "store: session " + in_quotes(session_id) + ": snapshot at seq " +
                           std::to_string(seq) + " refused: ";
  Borrowed c(*this);
  const auto in_tx = [&]() -> Status {
    // the payload first, with no lock on the session's row; then the row locked (appends
    // and takeovers wait for it) only to check and commit
    Params ins;
    ins.text(session_id).int8(seq).bytes(payload);
    Result r;
    std::string state;
    if (auto s = c->exec(insert.c_str(), ins, &r, "insert snapshot", PGRES_COMMAND_OK, &state);
        !s) {
      if (state == "23503") return not_found("store: no session " + in_quotes(session_id));
      return s;
    }
    Params check;
    check.text(session_id).int8(seq);
    if (auto s = c->exec("SELECT last_seq, lease_epoch, (SELECT MAX(seq) FROM checkpoints "
                         "WHERE session_id = $1 AND seq > $2) FROM sessions WHERE id = $1 "
                         "FOR NO KEY UPDATE",
                         check, &r, "check snapshot");
        !s) {
      return s;
    }
    if (r.rows() == 0) return not_found("store: no session " + in_quotes(session_id));
    const std::int64_t last = r.int8(0, 0), epoch = r.int8(0, 1);
    if (fence != 0 && fence != epoch) {
      return not_owner(what + "the lease epoch is " + std::to_string(epoch) + ", not the fence " +
                       std::to_string(fence) + " (the lease was lost)");
    }
    if (seq > last)
      return failed_precondition(what + "beyond the last stored event " + std::to_string(last));
    if (!r.null(0, 2)) {
      return failed_precondition(what + "older than the newest snapshot at seq " +
                                 std::to_string(r.int8(0, 2)));
    }
    Params prune;
    prune.text(session_id).int8(kCheckpointsKept);
    return c->exec(
        "DELETE FROM checkpoints WHERE session_id = $1 AND seq NOT IN "
        "(SELECT seq FROM checkpoints WHERE session_id = $1 ORDER BY seq DESC "
        "LIMIT $2)",
        prune, &r, "prune snapshots", PGRES_COMMAND_OK);
  };
  if (auto s = c->command("BEGIN", "begin snapshot"); !s) return s;
  Status s = in_tx();
  if (s) s = c->command("COMMIT", "commit snapshot");
  if (!s && c->get()) c->command("ROLLBACK", "roll back snapshot");
  return s;
}

Status PostgresStore::do_latest_checkpoint(const std::string& session_id,
                                           std::optional<Checkpoint>* out, std::int64_t max_seq) {
  static constexpr const char* kSql =
      "SELECT c.seq, c.payload, c.created_at_ms FROM sessions s LEFT JOIN LATERAL "
      "(SELECT seq, payload, created_at_ms FROM checkpoints WHERE session_id = s.id AND "
      "seq <= $2 ORDER BY seq DESC LIMIT 1) c ON true WHERE s.id = $1";
  Params p;
  p.text(session_id).int8(max_seq);
  Borrowed c(*this);
  Result r;
  Status s = c->exec(kSql, p, &r, "read snapshot");
  if (!s && s.code() == StoreCode::kUnavailable) s = c->exec(kSql, p, &r, "read snapshot");
  if (!s) return s;
  if (r.rows() == 0) return not_found("store: no session " + in_quotes(session_id));
  if (r.null(0, 0)) return Status::ok();
  Checkpoint cp;
  cp.seq = r.int8(0, 0);
  cp.payload = std::string(r.bytes(0, 1));
  cp.created_at_ms = r.int8(0, 2);
  *out = std::move(cp);
  return Status::ok();
}

// --- leases: one statement each, by the database's clock

namespace {

const std::string& lease_columns() {
  static const std::string cols =
      std::string(
          "lease_owner, lease_address, lease_epoch, lease_expires_at_ms, "
          "lease_wanted_by, lease_wanted_at_ms, ") +
      kNowMs;
  return cols;
}

void read_lease_row(const Result& r, Lease* out) {
  out->owner = std::string(r.bytes(0, 0));
  out->address = std::string(r.bytes(0, 1));
  out->epoch = r.int8(0, 2);
  out->expires_at_ms = r.int8(0, 3);
  out->wanted_by = std::string(r.bytes(0, 4));
  out->wanted_at_ms = r.int8(0, 5);
  out->now_ms = r.int8(0, 6);
}

}  // namespace

Status PostgresStore::do_read_lease(const std::string& session_id, Lease* out) {
  static const std::string sql = "SELECT " + lease_columns() + " FROM sessions WHERE id = $1";
  Params p;
  p.text(session_id);
  Borrowed c(*this);
  Result r;
  Status s = c->exec(sql.c_str(), p, &r, "read lease");
  if (!s && s.code() == StoreCode::kUnavailable) s = c->exec(sql.c_str(), p, &r, "read lease");
  if (!s) return s;
  if (r.rows() == 0) return not_found("store: no session " + in_quotes(session_id));
  read_lease_row(r, out);
  return Status::ok();
}

Status PostgresStore::do_acquire_lease(const std::string& session_id, const std::string& owner,
                                       const std::string& address, std::int64_t ttl_ms,
                                       Lease* out) {
  // note: the row update waits for an in-flight append's transaction (the same row) and
  // re-checks the condition on the row as committed
  static const std::string sql =
      std::string(
          "UPDATE sessions SET lease_owner = $2, lease_address = $3, lease_wanted_by = '', "
          "lease_wanted_at_ms = 0, lease_epoch = lease_epoch + 1, lease_expires_at_ms = ") +
      kNowMs + " + $4 WHERE id = $1 AND (lease_owner = '' OR lease_owner = $2 OR " +
      "lease_expires_at_ms <= " + kNowMs + ") RETURNING " + lease_columns();
  // a refusal records the request (the holder hands over at its next renewal) in a statement
  // of its own, which may find the lease freed meanwhile: then the update is tried again (a
  // few times; then it is reported held)
  static const std::string want =
      std::string("UPDATE sessions SET lease_wanted_by = $2, lease_wanted_at_ms = ") + kNowMs +
      " WHERE id = $1 AND lease_owner <> '' AND lease_owner <> $2 AND lease_expires_at_ms > " +
      kNowMs + " RETURNING " + lease_columns();
  for (int attempt = 0; attempt < 3; ++attempt) {
    Params p;
    p.text(session_id).text(owner).text(address).int8(ttl_ms);
    Result r;
    {
      Borrowed c(*this);
      if (auto s = c->exec(sql.c_str(), p, &r, "acquire lease"); !s) return s;
    }
    if (r.rows() == 1) {
      read_lease_row(r, out);
      return Status::ok();
    }
    {
      Params w;
      w.text(session_id).text(owner);
      Borrowed c(*this);
      if (auto s = c->exec(want.c_str(), w, &r, "acquire lease"); !s) return s;
    }
    if (r.rows() == 1) {
      read_lease_row(r, out);
      return not_owner("store: " + holding(session_id, *out));
    }
    if (auto s = do_read_lease(session_id, out); !s) return s;  // kNotFound, or freed: again
  }
  return not_owner("store: session " + in_quotes(session_id) + " changed hands during the acquire");
}

Status PostgresStore::do_renew_lease(const std::string& session_id, const std::string& owner,
                                     std::int64_t epoch, std::int64_t ttl_ms, Lease* out) {
  static const std::string sql = std::string("UPDATE sessions SET lease_expires_at_ms = ") +
                                 kNowMs +
                                 " + $4 WHERE id = $1 AND lease_owner = $2 AND lease_epoch = $3 "
                                 "RETURNING " +
                                 lease_columns();
  Params p;
  p.text(session_id).text(owner).int8(epoch).int8(ttl_ms);
  Result r;
  {
    Borrowed c(*this);
    if (auto s = c->exec(sql.c_str(), p, &r, "renew lease"); !s) return s;
  }
  if (r.rows() == 1) {
    read_lease_row(r, out);
    return Status::ok();
  }
  if (auto s = do_read_lease(session_id, out); !s) return s;
  std::string m = "store: session " + in_quotes(session_id) + ": the holding of " +
                  in_quotes(owner) + " at epoch " + std::to_string(epoch) + " has ended";
  if (out->held()) m += "; " + holding(session_id, *out);
  return not_owner(std::move(m));
}

Status PostgresStore::do_release_lease(const std::string& session_id, const std::string& owner,
                                       std::int64_t epoch) {
  Params p;
  p.text(session_id).text(owner).int8(epoch);
  Result r;
  {
    Borrowed c(*this);
    if (auto s = c->exec("UPDATE sessions SET lease_owner = '', lease_address = '', "
                         "lease_expires_at_ms = 0 WHERE id = $1 AND lease_owner = $2 AND "
                         "lease_epoch = $3",
                         p, &r, "release lease", PGRES_COMMAND_OK);
        !s) {
      return s;
    }
  }
  if (r.affected() == 1) return Status::ok();
  Lease l;
  return do_read_lease(session_id, &l);  // kNotFound, or ok: taken over, nothing to release
}

// --- appends: the writer thread

void PostgresStore::do_append_events_async(const std::string& session_id, std::int64_t first_seq,
                                           std::vector<std::string> payloads, AppendDone done,
                                           std::int64_t fence) {
  {
    std::lock_guard lock(queue_mutex_);
    queue_.push_back(PendingAppend{session_id, first_seq, std::move(payloads), std::move(done),
                                   fence, Status::ok()});
  }
  queue_ready_.notify_one();
}

// Group commit: everything queued while a commit runs goes into the next one (up to
// kMaxGroup batches), so concurrent sessions share one transaction and one WAL flush.
void PostgresStore::run_writer() {
  std::vector<PendingAppend> queued, group;
  for (;;) {
    {
      std::unique_lock lock(queue_mutex_);
      queue_ready_.wait(lock, [&] { return stopping_ || !queue_.empty() || !queued.empty(); });
      if (queue_.empty() && queued.empty()) return;  // stopping, and everything is answered
      for (auto& p : queue_) queued.push_back(std::move(p));
      queue_.clear();
    }
    const std::size_t n = std::min(queued.size(), kMaxGroup);
    group.assign(std::make_move_iterator(queued.begin()),
                 std::make_move_iterator(queued.begin() + static_cast<std::ptrdiff_t>(n)));
    queued.erase(queued.begin(), queued.begin() + static_cast<std::ptrdiff_t>(n));
    commit_group(group);
    for (PendingAppend& p : group) p.done(std::move(p.result));
    group.clear();
  }
}

namespace {

// What one batch's statement said, while its transaction's outcome is not yet known.
enum class BatchState { kUnknown, kPassed, kRefused };

// The refusal of a batch whose statement updated nothing, named from the row as the
// statement's snapshot saw it (closed, last seq, epoch; no row: unknown session).
Status refusal(const std::string& session_id, std::int64_t first_seq, std::int64_t fence,
               const Result& r) {
  if (r.null(0, 1)) return not_found("store: no session " + in_quotes(session_id));
  const bool closed = r.boolean(0, 1);
  const std::int64_t last = r.int8(0, 2), epoch = r.int8(0, 3);
  const std::string what = "store: session " + in_quotes(session_id) + ": event seq " +
                           std::to_string(first_seq) + " refused: ";
  if (fence != 0 && fence != epoch) {
    return not_owner(what + "the lease epoch is " + std::to_string(epoch) + ", not the fence " +
                     std::to_string(fence) + " (the lease was lost)");
  }
  if (closed) return failed_precondition(what + "the session is closed");
  if (first_seq <= last)
    return already_exists(what + "already stored (last stored seq " + std::to_string(last) + ")");
  if (first_seq != last + 1) {
    return failed_precondition(what + "expected " + std::to_string(last + 1) +
                               " (a gap after last stored seq " + std::to_string(last) + ")");
  }
  // the row changed between the snapshot and the row lock (another writer, a takeover)
  if (fence != 0) return not_owner(what + "the lease changed hands during the append");
  return failed_precondition(what + "the log changed during the append; read it again");
}

}  // namespace

void PostgresStore::commit_group(std::span<PendingAppend> group) {
  if (auto s = writer_conn_->ensure(); !s) {
    for (PendingAppend& p : group) p.result = s;
    return;
  }
  bool lost = false;
  if (commit_pipelined(group, &lost)) return;
  if (lost) return settle_lost_commit(group);
  // a statement failed and the transaction with it: each other batch on its own, so the
  // failure is that batch's alone
  for (PendingAppend& p : group) {
    if (!p.result) continue;  // the failed one
    if (auto s = writer_conn_->ensure(); !s) {
      p.result = s;
      continue;
    }
    if (!commit_pipelined({&p, 1}, &lost) && lost) settle_lost_commit({&p, 1});
  }
}

bool PostgresStore::commit_pipelined(std::span<PendingAppend> group, bool* lost) {
  Connection& c = *writer_conn_;
  PGconn* pg = c.get();
  *lost = false;
  const auto answer_all = [&](const Status& s) {
    for (PendingAppend& p : group) p.result = s;
    return true;
  };
  if (!PQenterPipelineMode(pg)) return answer_all(c.failure("enter pipeline mode", nullptr));
  // send: BEGIN, one statement per batch, COMMIT, one sync
  bool sent = PQsendQueryParams(pg, "BEGIN", 0, nullptr, nullptr, nullptr, nullptr, 1) == 1;
  for (std::size_t i = 0; sent && i < group.size(); ++i) {
    Params p;
    p.text(group[i].session_id)
        .int8(group[i].fence)
        .int8(group[i].first_seq)
        .bytea_array(group[i].payloads);
    sent = PQsendQueryParams(pg, kAppendSql, p.size(), p.types(), p.values(), p.lengths(),
                             p.formats(), 1) == 1;
  }
  const bool commit_queued =
      sent && PQsendQueryParams(pg, "COMMIT", 0, nullptr, nullptr, nullptr, nullptr, 1) == 1;
  if (!commit_queued || PQpipelineSync(pg) != 1) {
    const Status s = c.failure("send appends", nullptr);
    c.drop();
    if (!commit_queued) return answer_all(s);  // no COMMIT went out: nothing committed
    // note: COMMIT queued and perhaps sent: its outcome is unknown
    for (PendingAppend& p : group) p.outcome_unknown = true;
    *lost = true;
    return false;
  }

  // receive, in the order sent; each query's results end with a null
  std::vector<BatchState> states(group.size(), BatchState::kUnknown);
  std::optional<Status> failure;         // the first statement (or BEGIN, COMMIT) that failed
  std::size_t failed_at = group.size();  // its batch; group.size(): BEGIN or COMMIT
  bool committed = false;
  bool broken = false;  // the connection went before the sync's answer
  Result r;
  const auto next = [&] {
    r = Result(PQgetResult(pg));
    if (!r.get()) return false;
    while (PGresult* extra = PQgetResult(pg)) PQclear(extra);  // up to the query's null
    return true;
  };
  const auto note_failure = [&](const char* what, std::size_t at) {
    if (r.status() == PGRES_PIPELINE_ABORTED || failure) return;
    failure = c.failure(what, r.get());
    failed_at = at;
    broken = broken || c.get() == nullptr;
  };
  if (!next()) {
    broken = true;
  } else if (r.status() != PGRES_COMMAND_OK) {
    note_failure("begin appends", group.size());
  }
  for (std::size_t i = 0; !broken && i < group.size(); ++i) {
    if (!next()) {
      broken = true;
    } else if (r.status() == PGRES_TUPLES_OK && r.rows() == 1) {
      states[i] = r.int8(0, 0) == 1 ? BatchState::kPassed : BatchState::kRefused;
      if (states[i] == BatchState::kRefused)
        group[i].result = refusal(group[i].session_id, group[i].first_seq, group[i].fence, r);
    } else {
      note_failure("append events", i);
    }
  }
  if (!broken && !next()) broken = true;
  if (!broken) {
    committed = r.status() == PGRES_COMMAND_OK;
    if (!committed) note_failure("commit appends", group.size());
  }
  if (!broken) broken = Result(PQgetResult(pg)).status() != PGRES_PIPELINE_SYNC;
  if (broken) {
    c.drop();  // a pipeline left half read is of no further use
  } else {
    PQexitPipelineMode(pg);
    if (PQtransactionStatus(pg) != PQTRANS_IDLE) c.command("ROLLBACK", "roll back appends");
  }

  if (committed) {
    ++commits_;
    for (std::size_t i = 0; i < group.size(); ++i)
      if (states[i] == BatchState::kPassed) group[i].result = Status::ok();
    return true;
  }
  if (broken && !failure) {
    // the connection went before COMMIT's answer and no statement had failed: it may have
    // committed. Refusals already heard stand (their statement wrote nothing)
    for (std::size_t i = 0; i < group.size(); ++i)
      group[i].outcome_unknown = states[i] != BatchState::kRefused;
    *lost = true;
    return false;
  }
  // nothing committed
  if (failure->code() == StoreCode::kUnavailable) return answer_all(*failure);  // the database
  if (group.size() == 1 || failed_at == group.size()) return answer_all(*failure);
  group[failed_at].result = *failure;  // the caller retries the others alone
  return false;
}

void PostgresStore::settle_lost_commit(std::span<PendingAppend> group) {
  // the answer to COMMIT was lost: read each batch's seqs back on a fresh connection. The
  // events there byte for byte: it committed (ok); none there: it did not (kUnavailable,
  // nothing written); seqs there with other bytes: another writer took them (refused)
  static constexpr const char* kSql =
      "SELECT seq, payload FROM events WHERE session_id = $1 AND seq >= $2 AND seq <= $3 "
      "ORDER BY seq";
  for (PendingAppend& p : group) {
    if (!p.outcome_unknown) continue;
    p.outcome_unknown = false;
    const std::string what = "store: session " + in_quotes(p.session_id) + ": event seq " +
                             std::to_string(p.first_seq) + ": ";
    if (p.payloads.empty()) {
      p.result = unavailable(what + "the connection was lost during the commit");
      continue;
    }
    Params q;
    q.text(p.session_id)
        .int8(p.first_seq)
        .int8(p.first_seq + static_cast<std::int64_t>(p.payloads.size()) - 1);
    Result r;
    if (auto s = writer_conn_->exec(kSql, q, &r, "read back appends"); !s) {
      p.result = unavailable(what +
                             "the connection was lost during the commit and its outcome is "
                             "unknown (reload the session before appending again): " +
                             s.message());
      continue;
    }
    std::size_t same = 0;
    for (int i = 0; i < r.rows(); ++i) {
      const std::size_t k = static_cast<std::size_t>(r.int8(i, 0) - p.first_seq);
      if (k < p.payloads.size() && r.bytes(i, 1) == p.payloads[k]) ++same;
    }
    if (r.rows() == 0) {
      p.result = unavailable(what + "the connection was lost and the commit did not happen");
    } else if (same == p.payloads.size() && r.rows() == static_cast<int>(same)) {
      p.result = Status::ok();
    } else if (p.fence != 0) {
      p.result = not_owner(what + "another writer stored these seqs (the lease was lost)");
    } else {
      p.result = already_exists(what + "another writer stored these seqs");
    }
  }
}

}  // namespace sculpt::store
