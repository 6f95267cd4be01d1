#include <cmath>

#include "adapter/events.h"
#include "session/session.h"

namespace sculpt::session {
namespace {

bool finite(const v1::Vec3& v) {
  return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z());
}

}  // namespace

void Session::submit(const std::shared_ptr<Participant>& participant,
                     const v1::ClientMessage& message) {
  const Clock::time_point arrival = Clock::now();
  if (!participant->take_token(arrival)) {
    if (metrics_) metrics_->events_refused.inc();
    participant->outbox().push_error(
        engine::resource_exhausted(
            "more than " + std::to_string(static_cast<long long>(options_.max_events_per_second)) +
            " messages per second; this one was dropped"),
        message.client_seq());
    return;
  }
  strand_->post([self = shared_from_this(), participant, message, arrival] {
    self->handle(participant, message, arrival);
  });
}

void Session::handle(const std::shared_ptr<Participant>& p, const v1::ClientMessage& message,
                     Clock::time_point arrival) {
  if (shut_down_) {
    p->outbox().push_error(shut_down_reason_, message.client_seq());
    return;
  }
  const auto refuse = [&](const engine::Status& s) {
    if (metrics_) metrics_->events_refused.inc();
    p->outbox().push_error(s, message.client_seq());
  };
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
      if (c.has_position())
        p->cursor_ = c.position();
      else
        p->cursor_.reset();
      presence_dirty_ = true;
      work_pending_ = true;
      // note: events applied while a flush was in flight must not wait for the tick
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
  const auto t0 = Clock::now();
  if (engine::Status s = apply_event(p->id(), event); !s) return refuse(s);
  if (event.has_dab()) {
    if (metrics_) {
      metrics_->dab_apply_seconds.observe(seconds_since(t0));
      metrics_->dabs_applied.inc();
    }
    p->tick_dabs_.push_back(event.dab().client_seq());
    pending_dab_arrivals_.push_back(arrival);
  }
  record(p->id(), event);
  pending_acks_.push_back({p, seq_, message.client_seq()});
  // note: checkpoint points depend on the event sequence only (never on tick timing), so a
  // replay of the same events checkpoints at the same seqs: `sculpt-server replay
  // --checkpoint-every N` reproduces this session bit for bit
  if (checkpoint_due()) return flush();
  // Flush when nothing waits behind this event: alone, a dab is published at once; under
  // load, the events queued behind it are applied first and share one flush (one fsync,
  // one encode per chunk), so batches grow with the load instead of latency. The tick
  // period bounds how long a busy strand may go without publishing.
  if (strand_->queued() == 0 || Clock::now() - last_flush_ >= options_.tick_period) flush_async();
}

engine::Status Session::apply_event(std::uint32_t key, const v1::StrokeEvent& event) {
  engine::Sculptor& s = *sculptor_;
  switch (event.event_case()) {
    case v1::StrokeEvent::kBegin: {
      engine::BrushSettings brush;
      if (engine::Status st = adapter::to_engine(event.begin(), brush); !st) return st;
      return s.begin_stroke(brush, key);
    }
    case v1::StrokeEvent::kDab: {
      engine::Dab dab;
      if (engine::Status st = adapter::to_engine(event.dab(), dab); !st) return st;
      return s.dab(dab, nullptr, key);
    }
    case v1::StrokeEvent::kEnd:
      return s.end_stroke(key);
    case v1::StrokeEvent::kUndo:
      return s.undo();
    case v1::StrokeEvent::kRedo:
      return s.redo();
    case v1::StrokeEvent::EVENT_NOT_SET:
      break;
  }
  return adapter::check_event(event);  // the adapter's one message for an empty event
}

void Session::record(std::uint32_t key, const v1::StrokeEvent& event) {
  v1::LoggedEvent logged;
  logged.set_participant_id(key);
  *logged.mutable_event() = event;
  pending_log_.push_back(logged.SerializeAsString());
  ++seq_;
  work_pending_ = true;
  if (metrics_) metrics_->events_applied.inc();
}

void Session::end_stroke_of(std::uint32_t key) {
  v1::StrokeEvent end;
  end.mutable_end();
  if (apply_event(key, end)) record(key, end);
}

}  // namespace sculpt::session
