#include "session/participant.h"

#include <algorithm>
#include <utility>

namespace sculpt::session {

Participant::Participant(std::uint32_t id, std::string display_name, bool viewer,
                         double events_per_second, const WorkLimits& work,
                         telemetry::Gauge* pending_bytes, std::string author)
    : id_(id),
      display_name_(std::move(display_name)),
      author_(std::move(author)),
      viewer_(viewer),
      outbox_(OutboxLimits{}, pending_bytes),
      rate_(events_per_second),
      tokens_(events_per_second),
      last_refill_(Clock::now()),
      budget_(work) {}

bool Participant::take_token(Clock::time_point now) {
  const double elapsed = std::chrono::duration<double>(now - last_refill_).count();
  last_refill_ = now;
  tokens_ = std::min(rate_, tokens_ + elapsed * rate_);
  if (tokens_ < 1.0) return false;
  tokens_ -= 1.0;
  return true;
}

}  // namespace sculpt::session
