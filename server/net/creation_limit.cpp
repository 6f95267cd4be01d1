#include "net/creation_limit.h"

#include <algorithm>

namespace sculpt::net {

grpc::Status CreationLimit::take(const std::string& address, Clock::time_point now) {
  if (per_hour_ == 0) return grpc::Status::OK;
  std::lock_guard lock(mutex_);
  sweep(now);
  std::deque<Clock::time_point>& slots = taken_[address];
  if (slots.size() >= per_hour_) {
    const auto wait = std::chrono::ceil<std::chrono::seconds>(slots.front() + kWindow - now);
    return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                        "this address created " + std::to_string(slots.size()) +
                            " sessions in the last hour, the limit; try again in " +
                            std::to_string(std::max<long long>(wait.count(), 1)) + " s");
  }
  slots.push_back(now);
  return grpc::Status::OK;
}

void CreationLimit::give_back(const std::string& address) {
  if (per_hour_ == 0) return;
  std::lock_guard lock(mutex_);
  const auto it = taken_.find(address);
  if (it == taken_.end() || it->second.empty()) return;
  it->second.pop_back();
  if (it->second.empty()) taken_.erase(it);
}

void CreationLimit::sweep(Clock::time_point now) {
  for (auto it = taken_.begin(); it != taken_.end();) {
    std::deque<Clock::time_point>& slots = it->second;
    while (!slots.empty() && slots.front() + kWindow <= now) slots.pop_front();
    it = slots.empty() ? taken_.erase(it) : std::next(it);
  }
}

std::string peer_address(std::string_view peer) {
  std::string_view rest;
  if (peer.starts_with("ipv4:")) {
    rest = peer.substr(5);
    return std::string(rest.substr(0, rest.rfind(':')));
  }
  if (peer.starts_with("ipv6:[")) {
    rest = peer.substr(6);
    return std::string(rest.substr(0, rest.find(']')));
  }
  return std::string(peer);
}

}  // namespace sculpt::net
