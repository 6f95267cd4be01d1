#include "adapter/authored_history.h"

#include "adapter/events.h"

namespace sculpt::adapter {

AuthoredHistory::AuthoredHistory(std::size_t budget_bytes, NameOf name_of)
    : history_(budget_bytes), name_of_(std::move(name_of)), authors_{""} {
  ids_[""] = 0;
}

engine::Author AuthoredHistory::intern(const std::string& author) {
  const auto [it, fresh] = ids_.try_emplace(author, authors_.size());
  if (fresh) authors_.push_back(author);
  return it->second;
}

std::optional<engine::Author> AuthoredHistory::find(const std::string& author) const {
  const auto it = ids_.find(author);
  if (it == ids_.end()) return std::nullopt;
  return it->second;
}

std::string AuthoredHistory::name(engine::Author author) const {
  if (name_of_ && author < authors_.size()) return name_of_(authors_[author]);
  return "another participant";
}

void AuthoredHistory::cut(engine::Sculptor& sculptor) {
  if (!journal_) return;
  engine::AdaptiveMesh& mesh = sculptor.mesh();
  auto record = mesh.end_edit();
  mesh.begin_edit();
  history_.add(journal_->step, journal_->author, std::move(record), mesh);
  journal_.reset();
}

engine::Status AuthoredHistory::apply(engine::Sculptor& sculptor, engine::StrokeKey key,
                                      const std::string& author, const v1::StrokeEvent& event) {
  switch (event.event_case()) {
    case v1::StrokeEvent::kBegin: {
      if (engine::Status s = apply_event(sculptor, key, event); !s) return s;
      const engine::Author id = intern(author);
      // note: the open strokes of one author share a step, as the engine's journal does
      auto [it, fresh] = open_steps_.try_emplace(id, OpenStep{next_step_, 0});
      if (fresh) ++next_step_;
      ++it->second.strokes;
      open_[key] = {it->second.step, id};
      return engine::Status::ok();
    }
    case v1::StrokeEvent::kDab: {
      const auto it = open_.find(key);
      if (it != open_.end() && journal_ && journal_->step != it->second.step) cut(sculptor);
      if (engine::Status s = apply_event(sculptor, key, event); !s) return s;
      journal_ = it->second;  // applied, so the stroke is open
      return engine::Status::ok();
    }
    case v1::StrokeEvent::kEnd:
      return end(sculptor, key, event);
    case v1::StrokeEvent::kUndo:
    case v1::StrokeEvent::kRedo: {
      // note: an author never seen has no steps; interning it would only grow the table
      const std::optional<engine::Author> id = find(author);
      return undo_or_redo(sculptor, id.value_or(authors_.size()),
                          event.event_case() == v1::StrokeEvent::kUndo);
    }
    case v1::StrokeEvent::EVENT_NOT_SET:
      break;
  }
  return apply_event(sculptor, key, event);  // the one message for an empty event
}

engine::Status AuthoredHistory::end(engine::Sculptor& sculptor, engine::StrokeKey key,
                                    const v1::StrokeEvent& event) {
  const auto it = open_.find(key);
  if (it == open_.end()) return apply_event(sculptor, key, event);  // the engine's refusal
  const OpenStroke stroke = it->second;
  OpenStep& step = open_steps_.at(stroke.author);
  const bool step_ends = step.strokes == 1;
  // note: before the Sculptor closes the journal (the last stroke), so its history stays
  // empty; and before a step closes, so its last part is in it
  if (sculptor.open_strokes().size() == 1 ||
      (step_ends && journal_ && journal_->step == stroke.step))
    cut(sculptor);
  const std::size_t faces = sculptor.mesh().mesh().n_faces();
  if (engine::Status s = apply_event(sculptor, key, event); !s) return s;
  open_.erase(it);
  if (step_ends) {
    open_steps_.erase(stroke.author);
    history_.close(stroke.step);
  } else {
    --step.strokes;
  }
  // note: ending the last stroke may compact the mesh (handles renumbered, the Sculptor's
  // history dropped); then ours goes too
  if (sculptor.mesh().mesh().n_faces() < faces) history_.clear();
  return engine::Status::ok();
}

engine::Status AuthoredHistory::undo_or_redo(engine::Sculptor& sculptor, engine::Author author,
                                             bool undo) {
  const char* verb = undo ? "undo" : "redo";
  if (sculptor.in_stroke()) {
    for (const auto& [key, stroke] : open_)
      if (stroke.author != author)
        return engine::failed_precondition(std::string("cannot ") + verb + " while " +
                                           name(stroke.author) +
                                           " is sculpting; try again when the stroke ends");
    return engine::failed_precondition(std::string("cannot ") + verb + " while a stroke is open");
  }
  if (author >= authors_.size())
    return engine::failed_precondition(std::string("nothing to ") + verb);
  const engine::SharedUndoResult r =
      undo ? history_.undo(author, sculptor.mesh()) : history_.redo(author, sculptor.mesh());
  switch (r.kind) {
    case engine::SharedUndoResult::Kind::kDone:
      return engine::Status::ok();
    case engine::SharedUndoResult::Kind::kNothing:
      return engine::failed_precondition(std::string("nothing to ") + verb);
    case engine::SharedUndoResult::Kind::kConflict:
      break;
  }
  std::string who;
  for (std::size_t i = 0; i < r.changed_by.size(); ++i) {
    if (i) who += i + 1 == r.changed_by.size() ? " and " : ", ";
    who += name(r.changed_by[i]);
  }
  return engine::failed_precondition(std::string(undo ? "cannot undo your last stroke: "
                                                      : "cannot redo your last undone stroke: ") +
                                     who + (r.changed_by.size() > 1 ? " have" : " has") +
                                     " changed that region since; nothing was " +
                                     (undo ? "undone" : "redone"));
}

void AuthoredHistory::clear() {
  history_.clear();
  journal_.reset();
}

std::size_t AuthoredHistory::undo_depth(const std::string& author) const {
  const auto id = find(author);
  return id ? history_.undo_depth(*id) : 0;
}

std::size_t AuthoredHistory::redo_depth(const std::string& author) const {
  const auto id = find(author);
  return id ? history_.redo_depth(*id) : 0;
}

}  // namespace sculpt::adapter
