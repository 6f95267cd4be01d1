#pragma once
// LeaseKeeper: the leases of the sessions this replica serves (docs/cluster.md, "Leases").
// A replica of a cluster serves a session only while it holds the session's lease in the
// shared store; the lease's epoch fences every write the session makes (store/session_store.h),
// so a replica that lost it (paused past the expiry, cut off) writes nothing.
//
// The keeper takes a lease when the registry loads a session, renews every lease it holds
// every ttl / 4 on a thread of its own (store round trips never hold a strand or the
// ticker), and tells the registry which holdings must end (ending()):
// - its own deadline passed: the start of the last successful renewal + 3/4 of the ttl, so
//   the replica stops serving before the store's expiry (the store's clock starts later
//   than the request did) even when the store cannot be reached to say so;
// - a renewal was refused (another replica holds it now: the lease was lost);
// - another replica asked for it (the proxy routes the session there now: hand it over).
// The registry then ends the session's streams with UNAVAILABLE and releases the lease.

#include <condition_variable>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "engine/errors.h"
#include "session/session_metrics.h"
#include "store/session_store.h"
#include "telemetry/metrics.h"

namespace sculpt::session {

struct OwnershipOptions {
  std::string replica_id;  // [A-Za-z0-9_-]{1,64}; empty: one process, no leases
  std::string advertise;   // host:port clients can reach this replica at (a routing hint)
  Clock::duration lease_ttl = std::chrono::seconds(2);
  bool enabled() const { return !replica_id.empty(); }
};

// A holding that must end, and why (for the log and the streams' UNAVAILABLE).
struct EndingLease {
  std::string session_id;
  std::int64_t epoch = 0;
  std::string why;      // "expired", "lost" or "wanted by <replica>"
  bool release = true;  // false when it is no longer ours to release
};

class LeaseKeeper {
 public:
  LeaseKeeper(store::SessionStore& store, OwnershipOptions options, telemetry::Registry* metrics);
  ~LeaseKeeper();  // stops renewing; releases nothing (the registry releases what it ends)
  LeaseKeeper(const LeaseKeeper&) = delete;
  LeaseKeeper& operator=(const LeaseKeeper&) = delete;

  const OwnershipOptions& options() const { return options_; }

  // Takes the session's lease for this replica: ok with *epoch set (the fence of its
  // writes), or UNAVAILABLE naming the replica that holds it (*owner_address set to its
  // advertised address when known), NOT_FOUND for an unknown session, UNAVAILABLE when the
  // store cannot be reached. Renewals start at once.
  engine::Status acquire(const std::string& session_id, std::int64_t* epoch,
                         std::string* owner_address);
  // Stops renewing the holding and releases it in the store (best effort: a lease that
  // cannot be released expires by itself).
  void release(const std::string& session_id, std::int64_t epoch, bool in_store = true);
  // The holdings that must end now (see above); each is reported once and no longer renewed.
  std::vector<EndingLease> ending();
  std::size_t held() const;

 private:
  struct Holding {
    std::int64_t epoch = 0;
    Clock::time_point deadline;  // stop serving by then unless renewed
    std::string ending;          // why it must end; empty: it goes on
    bool release = true;
    bool reported = false;
  };
  void run();
  void renew_all();

  store::SessionStore& store_;
  const OwnershipOptions options_;
  telemetry::Counter* taken_ = nullptr;
  telemetry::Counter* takeovers_ = nullptr;
  telemetry::Counter* renewed_ = nullptr;
  telemetry::Counter* lost_ = nullptr;
  telemetry::Counter* handed_over_ = nullptr;

  mutable std::mutex mutex_;
  std::map<std::string, Holding> holdings_;
  bool stopping_ = false;
  std::condition_variable wake_;
  std::thread renewer_;  // last: starts once everything above exists
};

}  // namespace sculpt::session
