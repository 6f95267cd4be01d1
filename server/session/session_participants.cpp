#include <algorithm>

#include "session/session.h"

namespace sculpt::session {

std::shared_ptr<Participant> Session::join(const std::string& display_name,
                                           std::uint64_t resume_after_seq, bool viewer,
                                           std::string author) {
  {
    std::lock_guard lock(attach_mutex_);
    if (closing_) return nullptr;
    ++attached_;
  }
  touch();
  const std::uint32_t id = viewer ? 0 : next_participant_id_++;
  if (viewer)
    author.clear();
  else if (author.empty())
    author = new_author_token();
  auto p = std::make_shared<Participant>(
      id, display_name, viewer, options_.max_events_per_second, options_.work,
      metrics_ ? &metrics_->outbox_pending_bytes : nullptr, std::move(author));
  if (metrics_) metrics_->participants.inc();
  strand_->post(
      [self = shared_from_this(), p, resume_after_seq] { self->welcome(p, resume_after_seq); });
  return p;
}

void Session::leave(const std::shared_ptr<Participant>& participant) {
  if (metrics_) metrics_->participants.dec();
  {
    std::lock_guard lock(attach_mutex_);
    --attached_;
  }
  touch();
  participant->left_ = true;  // its events still queued are dropped (none was acknowledged)
  strand_->post([self = shared_from_this(), participant] {
    if (participant->viewer()) {
      std::erase(self->viewers_, participant);
      self->presence_dirty_ = true;  // the viewer count, in the next tick's flush
      self->work_pending_ = true;
    } else {
      if (self->sculptor_->in_stroke(participant->id())) self->end_stroke_of(participant->id());
      self->participants_.erase(participant->id());
      self->presence_dirty_ = true;
      self->flush();  // the end is logged (and a due checkpoint taken) before anything else
    }
    participant->outbox().close(engine::Status(engine::ErrorCode::kOk, "left"));
    self->update_summary();
  });
}

std::vector<std::shared_ptr<Participant>> Session::recipients() const {
  std::vector<std::shared_ptr<Participant>> all;
  all.reserve(participants_.size() + viewers_.size());
  for (const auto& [id, p] : participants_) all.push_back(p);
  all.insert(all.end(), viewers_.begin(), viewers_.end());
  return all;
}

void Session::welcome(const std::shared_ptr<Participant>& p, std::uint64_t resume_after_seq) {
  if (shut_down_) {
    p->outbox().close(shut_down_reason_);
    return;
  }
  flush();  // the newcomer starts from the published state, with nothing in flight
  if (p->viewer()) {
    viewers_.push_back(p);
    presence_dirty_ = true;  // the viewer count (send_presence below, to everyone)
  } else {
    participants_[p->id()] = p;
    authors_[p->author()] = {p->display_name(), p->id()};
    presence_dirty_ = true;
  }
  update_summary();
  v1::Joined joined;
  joined.set_participant_id(p->id());
  joined.set_author(p->author());
  v1::SessionInfo* info = joined.mutable_session();
  *info = to_session_info(summary());
  info->set_seq(published_seq_);
  p->outbox().push_joined(joined);

  std::vector<EncodedChunk> updates;
  std::vector<std::uint32_t> removed;
  if (chunks_.changes_since(resume_after_seq, published_seq_, &updates, &removed)) {
    p->outbox().push_changes(published_seq_, updates, removed, {});
  } else {
    p->outbox().push_snapshot(chunks_.snapshot(published_seq_));
    if (metrics_) metrics_->snapshots_sent.inc();
  }
  send_presence();
}

void Session::send_presence() {
  presence_dirty_ = false;
  auto presence = std::make_shared<v1::Presence>();
  for (const auto& [id, p] : participants_) {
    v1::Participant* out = presence->add_participants();
    out->set_participant_id(id);
    out->set_display_name(p->display_name());
    if (p->cursor_) *out->mutable_cursor() = *p->cursor_;
    out->set_brush_radius(p->cursor_radius_);
    out->set_brush_tool(p->cursor_tool_);
    if (p->stroke_brush_) out->set_stroking_tool(p->stroke_tool_);
  }
  presence->set_viewers(static_cast<std::uint32_t>(viewers_.size()));
  presence->set_server_busy(busy_);
  presence->set_lag_ms(lag_ms_told_);
  for (const auto& p : recipients()) p->outbox().push_presence(presence);
}

void Session::update_summary() {
  std::lock_guard lock(summary_mutex_);
  summary_.seq = published_seq_;
  summary_.faces = static_cast<std::uint32_t>(sculptor_->mesh().n_live_faces());
  summary_.participants = static_cast<std::uint32_t>(participants_.size());
  if (options_.memory) {
    const engine::AdaptiveMesh& mesh = sculptor_->mesh();
    const std::uint64_t bytes = MemoryBudget::session_bytes(
        mesh.n_live_faces() + mesh.n_deleted_faces(), chunks_.bytes(), history_.bytes());
    options_.memory->update(memory_bytes_, bytes);
    memory_bytes_ = bytes;
  }
}

}  // namespace sculpt::session
