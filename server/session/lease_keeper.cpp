#include "session/lease_keeper.h"

#include <utility>

#include "telemetry/log.h"

namespace sculpt::session {
namespace {

using telemetry::Level;
using telemetry::log;

std::int64_t to_ms(Clock::duration d) {
  return std::chrono::duration_cast<std::chrono::milliseconds>(d).count();
}

}  // namespace

LeaseKeeper::LeaseKeeper(store::SessionStore& store, OwnershipOptions options,
                         telemetry::Registry* metrics)
    : store_(store), options_(std::move(options)) {
  if (metrics) {
    taken_ = &metrics->counter("sculpt_leases_taken_total", "Session leases this replica took");
    takeovers_ = &metrics->counter("sculpt_takeovers_total",
                                   "Leases taken that another replica held before (a failover or "
                                   "a hand-over)");
    renewed_ = &metrics->counter("sculpt_leases_renewed_total", "Lease renewals that succeeded");
    lost_ = &metrics->counter("sculpt_leases_lost_total",
                              "Holdings that ended without a hand-over: a renewal refused, or "
                              "the deadline passed before a renewal succeeded");
    handed_over_ = &metrics->counter("sculpt_leases_handed_over_total",
                                     "Sessions handed to a replica that asked for them");
    metrics->gauge_fn("sculpt_sessions_owned", "Sessions whose lease this replica holds",
                      [this] { return static_cast<double>(held()); });
  }
  renewer_ = std::thread([this] { run(); });
}

LeaseKeeper::~LeaseKeeper() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  renewer_.join();
}

engine::Status LeaseKeeper::acquire(const std::string& session_id, std::int64_t* epoch,
                                    std::string* owner_address) {
  const Clock::time_point started = Clock::now();
  store::Lease lease;
  const store::Status s = store_.acquire_lease(session_id, options_.replica_id, options_.advertise,
                                               to_ms(options_.lease_ttl), &lease);
  switch (s.code()) {
    case store::StoreCode::kOk:
      break;
    case store::StoreCode::kNotOwner:
      *owner_address = lease.address;
      return engine::unavailable("session " + session_id + " is served by replica " + lease.owner +
                                 (lease.address.empty() ? "" : " at " + lease.address) +
                                 "; retry (the proxy routes it there)");
    case store::StoreCode::kNotFound:
      return engine::not_found(s.message());
    case store::StoreCode::kUnavailable:
      return engine::unavailable("the session store is unreachable: " + s.message());
    default:
      return engine::internal_error("taking the lease of session " + session_id + ": " +
                                    s.message());
  }
  *epoch = lease.epoch;
  if (taken_) taken_->inc();
  // note: epoch 1 is the first holding ever; a later one follows some other holding
  if (takeovers_ && lease.epoch > 1) takeovers_->inc();
  {
    std::lock_guard lock(mutex_);
    Holding& h = holdings_[session_id];
    h = Holding{};
    h.epoch = lease.epoch;
    h.deadline = started + options_.lease_ttl * 3 / 4;
  }
  log(Level::kInfo, "lease taken", {{"session", session_id}, {"epoch", lease.epoch}});
  return engine::Status::ok();
}

void LeaseKeeper::release(const std::string& session_id, std::int64_t epoch, bool in_store) {
  {
    std::lock_guard lock(mutex_);
    const auto it = holdings_.find(session_id);
    if (it != holdings_.end() && it->second.epoch == epoch) holdings_.erase(it);
  }
  if (!in_store) return;
  if (store::Status s = store_.release_lease(session_id, options_.replica_id, epoch); !s)
    log(Level::kWarn, "lease not released (it expires by itself)",
        {{"session", session_id}, {"epoch", epoch}, {"error", s.message()}});
}

std::vector<EndingLease> LeaseKeeper::ending() {
  const Clock::time_point now = Clock::now();
  std::vector<EndingLease> out;
  std::lock_guard lock(mutex_);
  for (auto& [id, h] : holdings_) {
    if (h.reported) continue;
    if (h.ending.empty() && now >= h.deadline) {
      h.ending = "expired";
      if (lost_) lost_->inc();
    }
    if (h.ending.empty()) continue;
    h.reported = true;
    out.push_back({id, h.epoch, h.ending, h.release});
  }
  return out;
}

std::size_t LeaseKeeper::held() const {
  std::lock_guard lock(mutex_);
  return holdings_.size();
}

void LeaseKeeper::run() {
  const Clock::duration period =
      std::max<Clock::duration>(options_.lease_ttl / 4, std::chrono::milliseconds(10));
  std::unique_lock lock(mutex_);
  while (!stopping_) {
    wake_.wait_for(lock, period, [this] { return stopping_; });
    if (stopping_) break;
    lock.unlock();
    renew_all();
    lock.lock();
  }
}

void LeaseKeeper::renew_all() {
  std::vector<std::pair<std::string, std::int64_t>> due;
  {
    std::lock_guard lock(mutex_);
    for (const auto& [id, h] : holdings_)
      if (h.ending.empty()) due.emplace_back(id, h.epoch);
  }
  const std::int64_t ttl_ms = to_ms(options_.lease_ttl);
  for (const auto& [id, epoch] : due) {
    const Clock::time_point started = Clock::now();
    store::Lease lease;
    const store::Status s = store_.renew_lease(id, options_.replica_id, epoch, ttl_ms, &lease);
    std::lock_guard lock(mutex_);
    const auto it = holdings_.find(id);
    if (it == holdings_.end() || it->second.epoch != epoch || !it->second.ending.empty()) continue;
    Holding& h = it->second;
    if (s) {
      h.deadline = started + options_.lease_ttl * 3 / 4;
      if (renewed_) renewed_->inc();
      const bool wanted = !lease.wanted_by.empty() && lease.wanted_by != options_.replica_id &&
                          lease.now_ms - lease.wanted_at_ms < ttl_ms;
      if (wanted) {
        h.ending = "wanted by " + lease.wanted_by;
        if (handed_over_) handed_over_->inc();
      }
    } else if (s.code() == store::StoreCode::kNotOwner || s.code() == store::StoreCode::kNotFound) {
      h.ending = s.code() == store::StoreCode::kNotOwner ? "lost" : "deleted";
      h.release = false;
      if (lost_) lost_->inc();
    } else {
      // the store is unreachable: the deadline ends the holding unless a renewal gets through
      log(Level::kWarn, "lease renewal failed", {{"session", id}, {"error", s.message()}});
    }
  }
}

}  // namespace sculpt::session
