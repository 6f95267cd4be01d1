#pragma once
// Undo and redo of whole strokes within a memory budget. Each entry is the EditRecord of
// one stroke; undo and redo cost what the stroke touched, never the whole mesh.
//
// History is one stack, undone and redone in order (the Sculptor's own, whoever stroked).
// SharedHistory is the history of a mesh several authors sculpt at once (a session, via
// adapter/authored_history.h): each author undoes and redoes only their own steps, also
// when other authors' later steps are still in effect, as long as the regions are apart.

#include <cstddef>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <unordered_map>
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

// Who made a step; 0 is an author like the others (the one of a log written before authors
// existed, where everyone is 0 and so undo is session-wide, as it was).
using Author = std::uint64_t;
// A step (one stroke) as the caller names it; ids increase with the time steps begin.
using StepId = std::uint64_t;

// The outcome of SharedHistory::undo / redo.
struct SharedUndoResult {
  enum class Kind {
    kDone,      // the step was undone / redone
    kNothing,   // the author has no step to undo / redo
    kConflict,  // refused, nothing changed: others changed what the step would restore
  };
  Kind kind = Kind::kNothing;
  // kConflict: the authors whose later changes (strokes, undos or redos) touched the
  // step's elements, most recent first, each once
  std::vector<Author> changed_by;
};

// The rules (docs/server.md, "Undo"):
// - undo takes back the author's newest step still in effect, redo re-applies the author's
//   most recently undone step; nobody else's steps move;
// - a step's footprint is every vertex, edge and face its records changed or appended (not
//   what they only recorded: a collapse's star left as it was, a face only moved to another
//   chunk); undo
//   is allowed when every element of the footprint still holds the value the step left,
//   redo when each still holds the value the step's undo left; otherwise it is refused,
//   nothing changes, and the result names who changed those elements since. An element
//   changed and changed back (a later stroke undone again) holds its value again: values
//   are tracked by stamps that undo restores, not by time;
// - a new step of an author drops that author's redo steps; others' steps do not (a redo
//   whose region someone changed meanwhile is refused as above, and allowed again if they
//   undo that change);
// - author 0's steps are restored in stack order (AdaptiveMesh's own undo, bit-identical, as
//   History does) while the mesh is exactly the state the step left; every other author's in
//   place (EditRecord::undo_in_place), whose appended elements keep their slots, so another
//   author's later stroke never takes the slots a redo needs;
// - the budget counts records, footprints and stamps; over it, the oldest closed steps go
//   (their undo or redo is lost), never the newest step nor an open one.
// Deterministic: the same calls in the same order give the same mesh, bit for bit.
class SharedHistory {
 public:
  explicit SharedHistory(std::size_t budget_bytes) : budget_bytes_(budget_bytes) {}

  // Adds `record` (closed by the mesh's end_edit just now, so `mesh` is the state it left)
  // as the next part of step `step` of `author`; the first part of a new step drops the
  // author's redo steps. A no-op record adds nothing.
  void add(StepId step, Author author, std::unique_ptr<EditRecord> record,
           const AdaptiveMesh& mesh);
  // The step has all its parts: it can be undone (and dropped by the budget) from now on.
  void close(StepId step);

  // Undo / redo the author's step as the rules above say. Never while the mesh has an open
  // edit.
  SharedUndoResult undo(Author author, AdaptiveMesh& mesh);
  SharedUndoResult redo(Author author, AdaptiveMesh& mesh);

  // Drops everything (the mesh was rebuilt or compacted: handles renumbered).
  void clear();
  std::size_t undo_depth(Author author) const;
  std::size_t redo_depth(Author author) const;
  std::size_t steps() const { return steps_.size(); }
  std::size_t bytes() const { return bytes_; }

 private:
  using Key = std::uint64_t;  // element kind << 32 | handle index
  struct Segment {
    std::unique_ptr<EditRecord> record;
    StepId step = 0;
    // every element written or appended, with the stamp it held before
    std::vector<std::pair<Key, std::uint64_t>> footprint;
    std::size_t bytes() const;
  };
  struct Step {
    Author author = 0;
    bool closed = false;
    bool undone = false;
    std::vector<std::uint64_t> segments;  // ids, in the order applied
  };
  struct Stamp {
    std::uint64_t value = 0;  // the segment whose value the element holds; 0: older
    Author changed_by = 0;    // who wrote it last (a stroke, an undo or a redo)
    std::uint32_t refs = 0;   // footprints that name the element
  };
  static constexpr std::size_t kStampBytes = 64;  // one map entry, roughly

  std::uint64_t stamp_of(Key key) const;
  // Checks every footprint element of `step` (undo: newest part first) against the stamps,
  // as they would be part after part; fills `changed_by` with who broke it.
  bool check(const Step& step, bool undo, std::vector<Author>& changed_by) const;
  void drop_step(StepId id);
  void forget(std::vector<std::uint64_t>& chain, std::uint64_t segment);
  void enforce_budget();

  std::size_t budget_bytes_;
  std::size_t bytes_ = 0;
  std::uint64_t next_segment_ = 1;
  std::map<std::uint64_t, Segment> segments_;  // by id: the order applied
  std::map<StepId, Step> steps_;
  std::map<Author, std::vector<StepId>> done_, undone_;  // per author, newest last
  std::unordered_map<Key, Stamp> stamps_;
  // note: `exact_` lists segments in effect such that the mesh is exactly the state the last
  // one left, and undoing them in stack order keeps it so; `exact_undone_` likewise for
  // redo. Anything restored in place clears both: from then on those states are gone.
  std::vector<std::uint64_t> exact_, exact_undone_;
};

}  // namespace sculpt::engine
