#pragma once
// Participant: one participant (or viewer) of a session: its identity, its Outbox (what it
// has yet to be sent, session/outbox.h), its message rate and its work budget
// (session/work_budget.h). The connection that drives it (net/participant_driver.h) reads
// the outbox and spends the budgets (Session::submit, on the connection's thread); the
// session's strand pushes to the outbox, settles the work budget and keeps the
// participant's presence (cursor), the brush of its open stroke and the dabs of its own that
// the next flush's Delta names.

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "engine/brush.h"
#include "sculpt/v1/sculpt.pb.h"
#include "session/outbox.h"
#include "session/session_metrics.h"
#include "session/work_budget.h"
#include "telemetry/metrics.h"

namespace sculpt::session {

// Hello.display_name and Rename.display_name: 1..64 bytes.
inline constexpr std::size_t kMaxDisplayNameBytes = 64;

class Participant {
 public:
  Participant(std::uint32_t id, std::string display_name, bool viewer, double events_per_second,
              const WorkLimits& work = {}, telemetry::Gauge* pending_bytes = nullptr,
              std::string author = {});

  std::uint32_t id() const { return id_; }  // 0 for viewers
  // The name it joined with, or its newest Rename; strand only (a Rename changes it there).
  const std::string& display_name() const { return display_name_; }
  // whose strokes it undoes and redoes (Hello.author); empty for viewers
  const std::string& author() const { return author_; }
  bool viewer() const { return viewer_; }
  Outbox& outbox() { return outbox_; }
  WorkBudget& budget() { return budget_; }
  // True once the participant has left: its events still queued are dropped.
  bool left() const { return left_; }

  // Token bucket (rate per second, burst of the same size). Called by the connection's
  // reader only.
  bool take_token(Clock::time_point now);

 private:
  friend class Session;
  const std::uint32_t id_;
  std::string display_name_;  // strand only after construction (Rename)
  const std::string author_;
  const bool viewer_;
  Outbox outbox_;
  const double rate_;
  double tokens_;
  Clock::time_point last_refill_;
  WorkBudget budget_;
  std::atomic<bool> left_{false};
  // the connection's reader only: the brush of the newest Begin it sent, to estimate dabs
  std::optional<engine::BrushSettings> sent_brush_;
  // strand only
  std::optional<engine::BrushSettings> stroke_brush_;       // of its open stroke
  v1::BrushTool stroke_tool_ = v1::BRUSH_TOOL_UNSPECIFIED;  // the same, as the wire says it
  std::optional<v1::Vec3> cursor_;
  float cursor_radius_ = 0.0f;  // Cursor.radius and tool of its newest cursor (presence)
  v1::BrushTool cursor_tool_ = v1::BRUSH_TOOL_UNSPECIFIED;
  std::vector<std::uint64_t> tick_dabs_;  // own Dab.client_seq applied since the last flush
};

}  // namespace sculpt::session
