#include <cmath>
#include <cstdio>

#include "adapter/events.h"
#include "session/dab_cost.h"
#include "session/session.h"

namespace sculpt::session {
namespace {

bool finite(const v1::Vec3& v) {
  return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z());
}

std::string fixed(double v, int digits = 1) {
  char text[32];
  std::snprintf(text, sizeof text, "%.*f", digits, v);
  return text;
}

// The model's estimate of a dab of the wire, with `brush` (0 when either does not convert:
// the strand refuses it then).
double estimate_ms(const engine::BrushSettings& brush, const v1::Dab& wire_dab) {
  engine::Dab dab;
  if (!adapter::to_engine(wire_dab, dab)) return 0.0;
  return estimate_dab_ms(brush, dab);
}

}  // namespace

Clock::duration Session::submit(const std::shared_ptr<Participant>& participant,
                                const v1::ClientMessage& message) {
  const Clock::time_point arrival = Clock::now();
  if (!participant->take_token(arrival)) {
    if (metrics_) metrics_->events_refused.inc();
    participant->outbox().push_error(
        engine::resource_exhausted(
            "more than " + std::to_string(static_cast<long long>(options_.max_events_per_second)) +
            " messages per second; this one was dropped"),
        message.client_seq());
    return {};
  }
  // the work this event asks for, as far as the reader can tell: a dab with the brush of
  // the newest Begin this participant sent (the strand checks it against the real one)
  Participant& p = *participant;
  double charge_ms = 0.0;
  if (message.has_event() && message.event().has_begin()) {
    engine::BrushSettings brush;
    if (adapter::to_engine(message.event().begin(), brush)) p.sent_brush_ = brush;
  } else if (message.has_event() && message.event().has_dab() && p.sent_brush_) {
    charge_ms = p.budget().corrected(estimate_ms(*p.sent_brush_, message.event().dab()));
  }
  const WorkLimits& work = options_.work;
  double refill_ms = 0.0;
  switch (p.budget().admit(charge_ms, arrival, &refill_ms)) {
    case WorkBudget::Admission::kAdmitted:
      break;
    case WorkBudget::Admission::kQueueFull:
      if (metrics_) {
        metrics_->events_refused.inc();
        metrics_->events_over_budget.inc();
      }
      p.outbox().push_error(
          engine::resource_exhausted("more than " + std::to_string(work.max_queued_events) +
                                     " of your events wait to be applied; this one was dropped"),
          message.client_seq());
      return {};
    case WorkBudget::Admission::kOverBudget:
      if (metrics_) {
        metrics_->events_refused.inc();
        metrics_->events_over_budget.inc();
      }
      p.outbox().push_error(
          engine::resource_exhausted(
              "engine budget spent: this dab is estimated at " + fixed(charge_ms) +
              " ms of engine time and your budget is " + fixed(work.engine_ms_per_second, 0) +
              " ms per second (burst " + fixed(work.burst_ms, 0) + " ms); this one was dropped"),
          message.client_seq());
      // note: its next message would be refused too until the bucket refills: the
      // connection waits that long before reading it
      return std::min<Clock::duration>(kMaxReadPause,
                                       std::chrono::duration_cast<Clock::duration>(
                                           std::chrono::duration<double, std::milli>(refill_ms)));
  }
  if (metrics_) {
    metrics_->queued_events.inc();
    metrics_->queued_engine_seconds.add(charge_ms / 1e3);
  }
  {
    std::lock_guard lock(queue_mutex_);
    if (queued_++ == 0) oldest_queued_ = arrival;
  }
  strand_->post([self = shared_from_this(), participant, message, arrival,
                 charge_ms] { self->handle(participant, message, arrival, charge_ms); },
                /*heavy=*/charge_ms > options_.heavy_dab_ms);
  return {};
}

engine::Status Session::admit_dab(const Participant& p, const v1::Dab& wire_dab,
                                  double* estimate) const {
  *estimate = 0.0;
  if (!p.stroke_brush_) return engine::Status::ok();  // the engine refuses it: no stroke
  engine::Dab dab;
  if (!adapter::to_engine(wire_dab, dab)) return engine::Status::ok();  // the engine's message
  const engine::BrushSettings& brush = *p.stroke_brush_;
  *estimate = estimate_dab_ms(brush, dab);
  const float detail = dab_detail_world(brush, dab);
  if (*estimate > options_.max_dab_ms) {
    const double ratio = brush.radius_world / detail;
    return engine::resource_exhausted(
        "dab too expensive: brush radius / detail size = " + fixed(ratio) + " (radius " +
        fixed(brush.radius_world, 3) + ", detail " + fixed(detail, 4) + ") is estimated at " +
        fixed(*estimate) + " ms of engine time, above the bound of " +
        fixed(options_.max_dab_ms, 0) + " ms; the largest ratio accepted for this tool" +
        (brush.mirror[0] || brush.mirror[1] || brush.mirror[2] ? " and mirroring" : "") + " is " +
        fixed(largest_ratio_within(brush, options_.max_dab_ms)));
  }
  if (options_.memory && detail > 0.0f) {
    const std::uint64_t growth = MemoryBudget::dab_growth_bytes(dab_cells(brush, detail));
    if (!options_.memory->fits(growth))
      return engine::resource_exhausted(
          "the server's memory budget (--max-memory " +
          std::to_string(options_.memory->max_bytes()) +
          " bytes) leaves no room: " + std::to_string(options_.memory->used_bytes()) +
          " bytes are estimated in use and this dab could refine up to " + std::to_string(growth) +
          " more; nothing was applied");
  }
  return engine::Status::ok();
}

void Session::handle(const std::shared_ptr<Participant>& p, const v1::ClientMessage& message,
                     Clock::time_point arrival, double charged_ms) {
  double estimate = 0.0, measured_ms = 0.0;
  struct Settle {  // on every way out: the budget and the backlog learn what it cost
    Session& s;
    Participant& p;
    double charged, &estimate, &measured;
    ~Settle() {
      p.budget().settle(charged, estimate, measured);
      if (s.metrics_) {
        s.metrics_->queued_events.dec();
        s.metrics_->queued_engine_seconds.sub(charged / 1e3);
      }
    }
  } settle{*this, *p, charged_ms, estimate, measured_ms};
  {
    std::lock_guard lock(queue_mutex_);
    if (--queued_ > 0) oldest_queued_ = arrival;
  }
  // note: never acknowledged, so dropped: nothing acknowledged is ever lost, and neither a
  // participant's backlog nor a stopping server waits for them
  if (p->left() || closing_ || shut_down_) {
    if (metrics_) metrics_->events_dropped.inc();
    if (!p->left())
      p->outbox().push_error(
          shut_down_ ? shut_down_reason_ : engine::unavailable("server shutting down"),
          message.client_seq());
    return;
  }
  const auto refuse = [&](const engine::Status& s) {
    if (metrics_) {
      metrics_->events_refused.inc();
      if (s.code() == engine::ErrorCode::kResourceExhausted) metrics_->events_over_budget.inc();
    }
    p->outbox().push_error(s, message.client_seq());
  };
  // note: while the store fails nothing could be made durable: every event hears why
  if (store_failing_ && message.has_event()) return refuse(store_failure_);
  // note: a viewer (a Watch, or a Join with the viewer key) has no stroke identity (id 0)
  if (p->viewer())
    return refuse(engine::permission_denied(
        "read-only: this stream joined with the viewer key; sculpting, undo, redo and a cursor "
        "need a Join with the editor key"));
  switch (message.message_case()) {
    case v1::ClientMessage::kCursor: {
      const v1::Cursor& c = message.cursor();
      if (c.has_position() && !finite(c.position()))
        return refuse(engine::invalid_argument("cursor position must be finite"));
      if (!std::isfinite(c.radius()) || c.radius() < 0.0f)
        return refuse(engine::invalid_argument("cursor radius must be finite and >= 0"));
      if (!v1::BrushTool_IsValid(c.tool()))
        return refuse(engine::invalid_argument("cursor tool " + std::to_string(c.tool()) +
                                               " is not a BrushTool"));
      if (c.has_position())
        p->cursor_ = c.position();
      else
        p->cursor_.reset();
      p->cursor_radius_ = c.radius();
      p->cursor_tool_ = c.tool();
      presence_dirty_ = true;
      work_pending_ = true;
      // note: events applied while a flush was in flight must not wait for the tick
      if (!pending_log_.empty() && flush_due()) flush_async();
      return;
    }
    case v1::ClientMessage::kRename: {
      const std::string& name = message.rename().display_name();
      if (name.empty() || name.size() > kMaxDisplayNameBytes)
        return refuse(engine::invalid_argument("display name must be 1.." +
                                               std::to_string(kMaxDisplayNameBytes) +
                                               " bytes, got " + std::to_string(name.size())));
      p->display_name_ = name;
      presence_dirty_ = true;
      work_pending_ = true;
      if (!pending_log_.empty() && strand_->queued() == 0) flush_async();
      return;
    }
    case v1::ClientMessage::kEvent:
      break;
    case v1::ClientMessage::kHello:
      return refuse(engine::invalid_argument("hello may only be the first message"));
    default:
      return refuse(engine::invalid_argument("empty client message"));
  }
  const v1::StrokeEvent& event = message.event();
  if (event.has_dab())
    if (engine::Status s = admit_dab(*p, event.dab(), &estimate); !s) return refuse(s);
  const auto t0 = Clock::now();
  const double cpu0 = thread_cpu_ms();
  if (engine::Status s = apply_event(p->id(), p->author(), event); !s) return refuse(s);
  if (event.has_begin()) {
    p->stroke_brush_.emplace();
    (void)adapter::to_engine(event.begin(), *p->stroke_brush_);  // applied: it converts
    p->stroke_tool_ = event.begin().brush().tool();
    presence_dirty_ = true;  // Participant.stroking_tool
  } else if (event.has_end()) {
    p->stroke_brush_.reset();
    presence_dirty_ = true;
  }
  if (event.has_dab()) {
    // note: the budget is settled in CPU time (the engine runs on this thread alone): in
    // wall time a machine busy with other work made every dab look several times dearer
    // and refused honest sculptors
    measured_ms = thread_cpu_ms() - cpu0;
    if (metrics_) {
      metrics_->dab_apply_seconds.observe(seconds_since(t0));
      metrics_->dabs_applied.inc();
      if (estimate > 0) metrics_->dab_cost_ratio.observe(measured_ms / estimate);
    }
    p->tick_dabs_.push_back(event.dab().client_seq());
    pending_dab_arrivals_.push_back(arrival);
    update_lag();
  }
  record(p->id(), event, p->author(), p->display_name());
  pending_acks_.push_back({p, seq_, message.client_seq()});
  // note: checkpoint points depend on the event sequence only (never on tick timing), so a
  // replay of the same events checkpoints at the same seqs: `sculpt-server replay
  // --checkpoint-every N` reproduces this session bit for bit
  if (checkpoint_due()) return flush();
  // Flush when nothing waits behind this event: alone, a dab is published at once; under
  // load, the events queued behind it are applied first and share one flush (one fsync,
  // one encode per chunk), so batches grow with the load instead of latency. The tick
  // period bounds how long a busy strand may go without publishing; a strand that fell
  // behind flushes only once per effective tick (update_lag), so that each chunk is encoded
  // once for more dabs until it has caught up.
  if (flush_due()) flush_async();
}

engine::Status Session::apply_event(std::uint32_t key, const std::string& author,
                                    const v1::StrokeEvent& event) {
  return history_.apply(*sculptor_, key, author, event);
}

void Session::record(std::uint32_t key, const v1::StrokeEvent& event, const std::string& author,
                     const std::string& author_name) {
  v1::LoggedEvent logged;
  logged.set_participant_id(key);
  *logged.mutable_event() = event;
  // note: a dab and an end belong to the stroke the begin opened; only these need an author
  if (event.has_begin() || event.has_undo() || event.has_redo()) logged.set_author(author);
  if (event.has_begin()) logged.set_author_name(author_name);
  logged.set_lease_epoch(lease_epoch_);
  pending_log_.push_back(logged.SerializeAsString());
  ++seq_;
  work_pending_ = true;
  if (metrics_) metrics_->events_applied.inc();
}

void Session::end_stroke_of(std::uint32_t key) {
  v1::StrokeEvent end;
  end.mutable_end();
  if (apply_event(key, {}, end)) record(key, end);
}

std::string Session::author_name(const std::string& author) const {
  for (const auto& [id, p] : participants_)
    if (p->author() == author)
      return p->display_name() + " (participant " + std::to_string(id) + ")";
  const auto it = authors_.find(author);
  if (it == authors_.end()) return "another participant";
  return it->second.name + " (participant " + std::to_string(it->second.participant_id) +
         ", who has left)";
}

}  // namespace sculpt::session
