#pragma once
// WorkBudget: what one participant may ask of its session's engine (docs/server.md,
// "Budgets"): a token bucket of engine milliseconds, refilled at `engine_ms_per_second` up
// to `burst_ms`, and a bound on its events posted to the strand and not yet handled there.
// Admission is by work, not by message: each event is charged its estimated engine time
// (session/dab_cost.h) times this participant's correction, a running ratio of the engine
// time its dabs took to what the model estimated for them. When an event has been handled
// the charge is settled against what it really cost (a dab that took longer than charged
// puts the bucket in debt, one that was dropped or refused is refunded), so a wrong estimate
// skews the moment of refusal, never the engine time a participant gets over time.
//
// Threading: admit() on the connection's reader, settle() on the session's strand; every
// method may be called from any thread (one small mutex).

#include <chrono>
#include <cstddef>
#include <mutex>

namespace sculpt::session {

struct WorkLimits {
  double engine_ms_per_second = 250.0;  // refill rate of the bucket
  double burst_ms = 500.0;              // its capacity (at least the largest admitted dab)
  std::size_t max_queued_events = 128;  // posted and not yet handled
};

class WorkBudget {
 public:
  enum class Admission { kAdmitted, kQueueFull, kOverBudget };

  explicit WorkBudget(const WorkLimits& limits);

  // The model's estimate scaled by this participant's correction.
  double corrected(double estimate_ms) const;
  // An event of charge `cost_ms` (0 for events the engine does next to nothing for): room in
  // the queue and `cost_ms` in the bucket (refilled up to `now`) -> taken and queued; else
  // refused and nothing changes. Over budget, `*refill_ms` (when given) is how long the
  // bucket takes to refill for `cost_ms`.
  Admission admit(double cost_ms, std::chrono::steady_clock::time_point now,
                  double* refill_ms = nullptr);
  // An admitted event left the queue having taken `measured_ms` of engine time (0: dropped or
  // refused) against its charge. `estimate_ms` > 0 with `measured_ms` > 0: a dab the engine
  // applied; the correction moves toward measured / estimate.
  void settle(double charged_ms, double estimate_ms, double measured_ms);

  std::size_t queued() const;
  double correction() const;
  double tokens_ms() const;  // may be negative (debt)
  const WorkLimits& limits() const { return limits_; }

 private:
  const WorkLimits limits_;
  mutable std::mutex mutex_;
  double tokens_ms_;
  std::chrono::steady_clock::time_point last_refill_;
  std::size_t queued_ = 0;
  double correction_ = 1.0;
};

}  // namespace sculpt::session
