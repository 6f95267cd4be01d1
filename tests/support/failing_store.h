#pragma once
// FailingStore: a SessionStore that passes every call to a real one, except that its writes
// (appends, checkpoints, creations) fail on command with the status a failing disk gives
// (SqliteStore says kInternal "commit failed: disk I/O error" for EIO and
// kResourceExhausted "disk full" for ENOSPC), until heal(). The tests of a session that
// survives a disk failing for a moment run their registry on it.

#include <atomic>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "store/session_store.h"

namespace sculpt::test {

class FailingStore final : public store::SessionStore {
 public:
  explicit FailingStore(std::unique_ptr<store::SessionStore> inner) : inner_(std::move(inner)) {}

  void fail_writes(store::Status why) {
    std::lock_guard lock(mutex_);
    fault_ = std::move(why);
  }
  void heal() { fail_writes(store::Status::ok()); }

 private:
  store::Status fault() const {
    std::lock_guard lock(mutex_);
    return fault_;
  }

  store::Status do_create_session(const std::string& id, const std::string& name,
                                  const std::string& base_kind, std::string_view base,
                                  const store::KeyHashes& keys) override {
    if (auto f = fault(); !f) return f;
    return inner_->create_session(id, name, base_kind, base, keys);
  }
  store::Status do_list_sessions(std::vector<store::SessionInfo>* out) override {
    return inner_->list_sessions(out);
  }
  store::Status do_load_session(const std::string& id, store::StoredSession* out) override {
    return inner_->load_session(id, out);
  }
  store::Status do_close_session(const std::string& id) override {
    if (auto f = fault(); !f) return f;
    return inner_->close_session(id);
  }
  store::Status do_delete_session(const std::string& id) override {
    if (auto f = fault(); !f) return f;
    return inner_->delete_session(id);
  }
  void do_append_events_async(const std::string& id, std::int64_t first_seq,
                              std::vector<std::string> payloads, store::AppendDone done,
                              std::int64_t fence) override {
    if (auto f = fault(); !f) return done(f);
    inner_->append_events_async(id, first_seq, std::move(payloads), std::move(done), fence);
  }
  store::Status do_read_events(const std::string& id, std::int64_t after_seq,
                               const store::EventVisitor& visit) override {
    return inner_->read_events(id, after_seq, visit);
  }
  store::Status do_put_checkpoint(const std::string& id, std::int64_t seq, std::string_view payload,
                                  std::int64_t fence) override {
    if (auto f = fault(); !f) return f;
    return inner_->put_checkpoint(id, seq, payload, fence);
  }
  store::Status do_latest_checkpoint(const std::string& id, std::optional<store::Checkpoint>* out,
                                     std::int64_t max_seq) override {
    return inner_->latest_checkpoint(id, out, max_seq);
  }
  store::Status do_acquire_lease(const std::string& id, const std::string& owner,
                                 const std::string& address, std::int64_t ttl_ms,
                                 store::Lease* out) override {
    return inner_->acquire_lease(id, owner, address, ttl_ms, out);
  }
  store::Status do_renew_lease(const std::string& id, const std::string& owner, std::int64_t epoch,
                               std::int64_t ttl_ms, store::Lease* out) override {
    return inner_->renew_lease(id, owner, epoch, ttl_ms, out);
  }
  store::Status do_release_lease(const std::string& id, const std::string& owner,
                                 std::int64_t epoch) override {
    return inner_->release_lease(id, owner, epoch);
  }
  store::Status do_read_lease(const std::string& id, store::Lease* out) override {
    return inner_->read_lease(id, out);
  }

  const std::unique_ptr<store::SessionStore> inner_;
  mutable std::mutex mutex_;
  store::Status fault_;
};

}  // namespace sculpt::test
