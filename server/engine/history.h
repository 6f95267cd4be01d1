#pragma once
// Undo and redo of whole strokes within a memory budget. Each entry is the EditRecord of
// one stroke; undo and redo cost what the stroke touched, never the whole mesh.

#include <cstddef>
#include <deque>
#include <memory>
#include <vector>

#include "engine/mesh/adaptive_mesh.h"
#include "engine/mesh/edit_record.h"

namespace sculpt::engine {

class History {
 public:
  explicit History(std::size_t budget_bytes) : budget_bytes_(budget_bytes) {}

  // Adds the record of a finished stroke; drops the redo stack, then the oldest strokes
  // while over budget (the newest is always kept).
  void push(std::unique_ptr<EditRecord> record);

  // Restore the state before the newest stroke / after the newest undone stroke. Return
  // false when there is nothing to undo / redo.
  bool undo(AdaptiveMesh& mesh);
  bool redo(AdaptiveMesh& mesh);

  void clear();
  std::size_t undo_depth() const { return undo_.size(); }
  std::size_t redo_depth() const { return redo_.size(); }
  std::size_t bytes() const { return bytes_; }

 private:
  void enforce_budget();

  std::size_t budget_bytes_;
  std::size_t bytes_ = 0;
  std::deque<std::unique_ptr<EditRecord>> undo_;
  std::vector<std::unique_ptr<EditRecord>> redo_;
};

}  // namespace sculpt::engine
