#include "store/session_store.h"

#include <future>
#include <utility>

#include "store/postgres_store.h"
#include "store/sqlite_store.h"

namespace sculpt::store {

namespace {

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

}  // namespace

bool is_valid_id(std::string_view id) {
  if (id.empty() || id.size() > kMaxIdLength) return false;
  for (const char c : id) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '_' || c == '-';
    if (!ok) return false;
  }
  return true;
}

namespace {

bool is_postgres_uri(std::string_view location) {
  return location.starts_with("postgresql://") || location.starts_with("postgres://");
}

}  // namespace

// note: the one place that picks the backend
std::unique_ptr<SessionStore> SessionStore::open(const std::string& location, std::string* error) {
  if (is_postgres_uri(location)) return PostgresStore::open(location, error);
  std::string_view dir = location;
  if (dir.starts_with("sqlite:")) dir.remove_prefix(7);
  return SqliteStore::open(std::string(dir), error);
}

// note: libpq takes a password in the URI's user info (user:password@) and as the query
// parameter password=; both are masked, and anything that is not a URI passes unchanged
std::string SessionStore::redact(const std::string& location) {
  if (!is_postgres_uri(location)) return location;
  std::string out = location;
  const std::size_t authority = out.find("://") + 3;
  const std::size_t query = out.find('?', authority);
  const std::size_t at = out.rfind('@', query == std::string::npos ? std::string::npos : query);
  if (at != std::string::npos && at >= authority) {
    const std::size_t colon = out.find(':', authority);
    if (colon < at) out.replace(colon + 1, at - colon - 1, "***");
  }
  for (std::size_t p = out.find('?'); p != std::string::npos; p = out.find('&', p + 1)) {
    if (out.compare(p + 1, 9, "password=") != 0) continue;
    const std::size_t value = p + 10;
    const std::size_t end = out.find('&', value);
    out.replace(value, (end == std::string::npos ? out.size() : end) - value, "***");
  }
  return out;
}

SessionStore::~SessionStore() = default;

Status SessionStore::create_session(const std::string& id, const std::string& name,
                                    const std::string& base_kind, std::string_view base,
                                    const KeyHashes& keys) {
  if (auto s = check_id(id); !s) return s;
  if (!is_valid_id(base_kind)) {
    return invalid_argument("store: base kind must match [A-Za-z0-9_-]{1,64}");
  }
  if (name.size() > kMaxNameBytes) {
    return invalid_argument("store: session name of " + std::to_string(name.size()) +
                            " bytes exceeds the limit of " + std::to_string(kMaxNameBytes));
  }
  if (keys.editor.size() > kMaxKeyHashBytes || keys.viewer.size() > kMaxKeyHashBytes) {
    return invalid_argument("store: a key hash is above the limit of " +
                            std::to_string(kMaxKeyHashBytes) + " bytes");
  }
  if (auto s = check_payload("session base", base.size()); !s) return s;
  return do_create_session(id, name, base_kind, base, keys);
}

Status SessionStore::list_sessions(std::vector<SessionInfo>* out) {
  out->clear();
  return do_list_sessions(out);
}

Status SessionStore::load_session(const std::string& id, StoredSession* out) {
  if (auto s = check_id(id); !s) return s;
  return do_load_session(id, out);
}

Status SessionStore::close_session(const std::string& session_id) {
  if (auto s = check_id(session_id); !s) return s;
  return do_close_session(session_id);
}

Status SessionStore::delete_session(const std::string& session_id) {
  if (auto s = check_id(session_id); !s) return s;
  return do_delete_session(session_id);
}

void SessionStore::append_events_async(const std::string& session_id, std::int64_t first_seq,
                                       std::vector<std::string> payloads, AppendDone done,
                                       std::int64_t fence) {
  // a refused batch writes nothing and never reaches the implementation
  Status checked = check_id(session_id);
  for (std::size_t i = 0; checked && i < payloads.size(); ++i)
    checked = check_payload("event payload", payloads[i].size());
  if (checked && first_seq < 1) {
    checked = invalid_argument("store: event seq " + std::to_string(first_seq) +
                               " is not positive (seqs are 1-based)");
  }
  if (checked && fence < 0) checked = invalid_argument("store: a fence epoch is never negative");
  if (!checked) return done(std::move(checked));
  do_append_events_async(session_id, first_seq, std::move(payloads), std::move(done), fence);
}

Status SessionStore::append_events(const std::string& session_id, std::int64_t first_seq,
                                   std::span<const std::string> payloads, std::int64_t fence) {
  std::promise<Status> promise;
  std::future<Status> result = promise.get_future();
  append_events_async(
      session_id, first_seq, std::vector<std::string>(payloads.begin(), payloads.end()),
      [&promise](Status s) { promise.set_value(std::move(s)); }, fence);
  return result.get();
}

Status SessionStore::read_events(const std::string& session_id, std::int64_t after_seq,
                                 const EventVisitor& visit) {
  if (auto s = check_id(session_id); !s) return s;
  return do_read_events(session_id, after_seq, visit);
}

Status SessionStore::put_checkpoint(const std::string& session_id, std::int64_t seq,
                                    std::string_view payload, std::int64_t fence) {
  if (auto s = check_id(session_id); !s) return s;
  if (auto s = check_payload("snapshot", payload.size()); !s) return s;
  if (seq < 0) {
    // note: appended, not one `+` chain: GCC 12 reports a bogus -Wrestrict on that at -O2
    std::string m = "store: session '";
    m += session_id;
    m += "': snapshot at seq " + std::to_string(seq) + " refused: the seq is negative";
    return invalid_argument(std::move(m));
  }
  if (fence < 0) return invalid_argument("store: a fence epoch is never negative");
  return do_put_checkpoint(session_id, seq, payload, fence);
}

Status SessionStore::latest_checkpoint(const std::string& session_id,
                                       std::optional<Checkpoint>* out, std::int64_t max_seq) {
  out->reset();
  if (auto s = check_id(session_id); !s) return s;
  return do_latest_checkpoint(session_id, out, max_seq);
}

}  // namespace sculpt::store

namespace sculpt::store {
namespace {

Status check_lease_args(std::string_view owner, std::int64_t ttl_ms) {
  if (!is_valid_id(owner))
    return invalid_argument("store: replica id must match [A-Za-z0-9_-]{1,64}");
  if (ttl_ms < 1 || ttl_ms > 3'600'000)
    return invalid_argument("store: a lease ttl must be 1..3600000 ms, got " +
                            std::to_string(ttl_ms));
  return Status::ok();
}

}  // namespace

Status SessionStore::acquire_lease(const std::string& session_id, const std::string& owner,
                                   const std::string& address, std::int64_t ttl_ms, Lease* out) {
  *out = {};
  if (auto s = check_id(session_id); !s) return s;
  if (auto s = check_lease_args(owner, ttl_ms); !s) return s;
  if (address.size() > kMaxAddressBytes)
    return invalid_argument("store: an advertised address is above " +
                            std::to_string(kMaxAddressBytes) + " bytes");
  return do_acquire_lease(session_id, owner, address, ttl_ms, out);
}

Status SessionStore::renew_lease(const std::string& session_id, const std::string& owner,
                                 std::int64_t epoch, std::int64_t ttl_ms, Lease* out) {
  *out = {};
  if (auto s = check_id(session_id); !s) return s;
  if (auto s = check_lease_args(owner, ttl_ms); !s) return s;
  if (epoch < 1) return invalid_argument("store: a lease epoch is at least 1");
  return do_renew_lease(session_id, owner, epoch, ttl_ms, out);
}

Status SessionStore::release_lease(const std::string& session_id, const std::string& owner,
                                   std::int64_t epoch) {
  if (auto s = check_id(session_id); !s) return s;
  if (auto s = check_lease_args(owner, 1); !s) return s;
  if (epoch < 1) return invalid_argument("store: a lease epoch is at least 1");
  return do_release_lease(session_id, owner, epoch);
}

Status SessionStore::read_lease(const std::string& session_id, Lease* out) {
  *out = {};
  if (auto s = check_id(session_id); !s) return s;
  return do_read_lease(session_id, out);
}

}  // namespace sculpt::store
