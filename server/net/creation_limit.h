#pragma once
// CreationLimit: at most N sessions created per caller address in any hour (sculpt-server
// --max-creates-per-hour), so that one caller cannot fill --max-sessions for good. gRPC's
// CreateSession (the peer address) and HTTP's POST /api/sessions (the remote address) count
// against the same allowance; the operator is exempt (net/access.h). A sliding window: each
// creation's slot comes back an hour after it was taken.
//
// Thread-safe (one mutex). Memory: one entry per address that created within the last hour
// (entries older than that are swept while taking).

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <cstddef>
#include <deque>
#include <map>
#include <mutex>
#include <string>
#include <string_view>

namespace sculpt::net {

class CreationLimit {
 public:
  using Clock = std::chrono::steady_clock;
  static constexpr std::chrono::seconds kWindow{3600};

  // `per_hour`: creations per address per window; 0 means no limit.
  explicit CreationLimit(std::size_t per_hour) : per_hour_(per_hour) {}

  // Takes a slot for `address` at `now`: OK, or RESOURCE_EXHAUSTED saying how many it had
  // and in how many seconds the next slot comes back. A creation that then fails gives its
  // slot back with give_back().
  grpc::Status take(const std::string& address, Clock::time_point now = Clock::now());
  // Returns the newest slot `address` took.
  void give_back(const std::string& address);

 private:
  void sweep(Clock::time_point now);  // requires mutex_

  const std::size_t per_hour_;
  std::mutex mutex_;
  std::map<std::string, std::deque<Clock::time_point>, std::less<>> taken_;  // oldest first
};

// The address part of a gRPC peer string ("ipv4:127.0.0.1:5000" -> "127.0.0.1",
// "ipv6:[::1]:5000" -> "::1"): what CreationLimit counts by, the same text the HTTP server
// gives as a remote address. Anything else is returned whole.
std::string peer_address(std::string_view grpc_peer);

}  // namespace sculpt::net
