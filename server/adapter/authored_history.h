#pragma once
// The undo history of a session whose participants sculpt one mesh: every stroke recorded
// under its author, undo and redo per author (engine::SharedHistory, whose header states the
// rules; docs/server.md, "Undo"). The live session and the replay of its log apply events
// here alike, so a log replays to the same mesh and the same history.
//
// Authors are opaque text: the session's Hello.author (a token a client keeps across its
// reconnects), written in the log with each begin, undo and redo (LoggedEvent.author).
// The empty author is the one of every event of a log written before authors existed:
// everyone is the same author there, so undo stays session-wide, as it was.
//
// How strokes become steps: the engine journals one edit while any stroke is open (strokes
// open at once share it). Here that journal is cut whenever a dab of another author's stroke
// follows, so each record has one author; the open strokes of one author make one step,
// closed when the last of them ends. The Sculptor's own history is left empty (the journal
// is cut before its end_stroke closes it) and its undo()/redo() are not used.

#include <cstddef>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "engine/errors.h"
#include "engine/history.h"
#include "engine/sculptor.h"
#include "sculpt/v1/sculpt.pb.h"

namespace sculpt::adapter {

class AuthoredHistory {
 public:
  // How a refusal names an author (e.g. "bob (participant 3)"); by default "another
  // participant".
  using NameOf = std::function<std::string(const std::string& author)>;

  explicit AuthoredHistory(std::size_t budget_bytes, NameOf name_of = {});

  // Applies `event` to `sculptor` as stroke `key`; `author` is the sender's (it matters for
  // a begin, an undo and a redo; a dab or an end belongs to the stroke `key` opened). As
  // adapter::apply_event, plus: undo and redo act on `author`'s own steps; refused with
  // kFailedPrecondition, nothing changed, while any stroke is open ("... while bob
  // (participant 3) is sculpting"), with nothing to undo / redo, or when someone changed
  // the step's region since ("... bob (participant 3) changed that region since ...").
  engine::Status apply(engine::Sculptor& sculptor, engine::StrokeKey key, const std::string& author,
                       const v1::StrokeEvent& event);

  // The sculptor was rebuilt (Sculptor::rebase, a reload): handles renumbered, history gone.
  // Call with no stroke open.
  void clear();

  std::size_t bytes() const { return history_.bytes(); }
  std::size_t undo_depth(const std::string& author) const;
  std::size_t redo_depth(const std::string& author) const;

 private:
  struct OpenStroke {
    engine::StepId step;
    engine::Author author;
  };
  struct OpenStep {
    engine::StepId step;
    int strokes = 0;  // open strokes of the author sharing it
  };

  engine::Author intern(const std::string& author);
  std::optional<engine::Author> find(const std::string& author) const;
  std::string name(engine::Author author) const;
  // the open journal becomes a record of the step whose dabs it holds; a new one opens
  void cut(engine::Sculptor& sculptor);
  engine::Status end(engine::Sculptor& sculptor, engine::StrokeKey key,
                     const v1::StrokeEvent& event);
  engine::Status undo_or_redo(engine::Sculptor& sculptor, engine::Author author, bool undo);

  engine::SharedHistory history_;
  NameOf name_of_;
  std::map<std::string, engine::Author> ids_;  // "" is 0
  std::vector<std::string> authors_;           // by id
  std::map<engine::StrokeKey, OpenStroke> open_;
  std::map<engine::Author, OpenStep> open_steps_;
  engine::StepId next_step_ = 1;
  // the step (and author) whose dabs the open journal holds, if any
  std::optional<OpenStroke> journal_;
};

}  // namespace sculpt::adapter
