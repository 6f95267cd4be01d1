#include "session/work_budget.h"

#include <algorithm>

namespace sculpt::session {
namespace {

// note: a quarter step toward each new ratio: a few dabs follow a change of brush or of the
// mesh under it, one odd dab (a page fault, a preempted thread) moves it little
constexpr double kCorrectionStep = 0.25;
// the correction stays within these: the model is never trusted less than this
constexpr double kMinCorrection = 0.25;
constexpr double kMaxCorrection = 16.0;

}  // namespace

WorkBudget::WorkBudget(const WorkLimits& limits)
    : limits_(limits),
      tokens_ms_(limits.burst_ms),
      last_refill_(std::chrono::steady_clock::now()) {}

double WorkBudget::corrected(double estimate_ms) const {
  std::lock_guard lock(mutex_);
  return estimate_ms * correction_;
}

WorkBudget::Admission WorkBudget::admit(double cost_ms, std::chrono::steady_clock::time_point now,
                                        double* refill_ms) {
  std::lock_guard lock(mutex_);
  if (queued_ >= limits_.max_queued_events) return Admission::kQueueFull;
  const double elapsed = std::chrono::duration<double>(now - last_refill_).count();
  if (elapsed > 0) {
    last_refill_ = now;
    tokens_ms_ = std::min(limits_.burst_ms, tokens_ms_ + elapsed * limits_.engine_ms_per_second);
  }
  if (cost_ms > 0 && tokens_ms_ < cost_ms) {
    if (refill_ms) *refill_ms = (cost_ms - tokens_ms_) / limits_.engine_ms_per_second * 1e3;
    return Admission::kOverBudget;
  }
  tokens_ms_ -= cost_ms;
  ++queued_;
  return Admission::kAdmitted;
}

void WorkBudget::settle(double charged_ms, double estimate_ms, double measured_ms) {
  std::lock_guard lock(mutex_);
  if (queued_ > 0) --queued_;
  tokens_ms_ = std::min(limits_.burst_ms, tokens_ms_ + charged_ms - measured_ms);
  if (estimate_ms > 0 && measured_ms > 0) {
    const double ratio = measured_ms / estimate_ms;
    correction_ = std::clamp(correction_ + kCorrectionStep * (ratio - correction_), kMinCorrection,
                             kMaxCorrection);
  }
}

std::size_t WorkBudget::queued() const {
  std::lock_guard lock(mutex_);
  return queued_;
}

double WorkBudget::correction() const {
  std::lock_guard lock(mutex_);
  return correction_;
}

double WorkBudget::tokens_ms() const {
  std::lock_guard lock(mutex_);
  return tokens_ms_;
}

}  // namespace sculpt::session
