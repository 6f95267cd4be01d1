#include "engine/history.h"

namespace sculpt::engine {

void History::push(std::unique_ptr<EditRecord> record) {
  for (const auto& r : redo_) bytes_ -= r->bytes();
  redo_.clear();
  bytes_ += record->bytes();
  undo_.push_back(std::move(record));
  enforce_budget();
}

bool History::undo(AdaptiveMesh& mesh) {
  if (undo_.empty()) return false;
  auto record = std::move(undo_.back());
  undo_.pop_back();
  bytes_ -= record->bytes();
  mesh.undo_edit(*record);  // fills the after-images on first use
  bytes_ += record->bytes();
  redo_.push_back(std::move(record));
  enforce_budget();
  return true;
}

bool History::redo(AdaptiveMesh& mesh) {
  if (redo_.empty()) return false;
  auto record = std::move(redo_.back());
  redo_.pop_back();
  mesh.redo_edit(*record);
  undo_.push_back(std::move(record));
  return true;
}

void History::clear() {
  undo_.clear();
  redo_.clear();
  bytes_ = 0;
}

void History::enforce_budget() {
  // oldest undo steps go first; redo steps are newer than every undo step's state
  while (bytes_ > budget_bytes_ && undo_.size() > 1) {
    bytes_ -= undo_.front()->bytes();
    undo_.pop_front();
  }
}

}  // namespace sculpt::engine
