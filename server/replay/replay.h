#pragma once
// The offline runner behind `sculpt-server replay`: base mesh + stroke file -> engine ->
// result mesh and a JSON report (docs/stroke-files.md lists its fields).

#include <cstdint>
#include <iosfwd>
#include <string>
#include <vector>

namespace sculpt::replay {

struct ReplayOptions {
  std::vector<std::string> bases;  // --base specs (adapter/base_mesh.h), at least one
  std::string strokes_path;        // --strokes: the stroke file (wire/stroke_file.h)
  std::string out_path;            // --out: result mesh (OBJ/PLY/OFF by extension); empty: none
  bool stats = false;              // --stats: add operators_ms, counts, stroked_region,
                                   // whole_mesh and seconds_stats
  // --checkpoint-every N: rebase (engine::Sculptor::rebase) after the first event that leaves
  // no stroke open N or more events after the previous rebase, as `sculpt-server serve
  // --checkpoint-every N` checkpoints a session; 0: never
  std::uint64_t checkpoint_every = 0;
};

// Builds the base mesh, applies every event of the stroke file in order through
// engine::Sculptor, timing each dab, writes the result mesh to out_path (when set) and
// prints one JSON object to `out`. A stroke left open at the end of the file is ended (with
// a warning on `err`).
// Returns 0 on success and 2 on bad input: an unknown base or stroke file, a malformed line
// or an event the engine rejects (reported on `err` as "path:line: message"; nothing is
// written or printed). Returns 1 when the result mesh cannot be written.
int run_replay(const ReplayOptions& options, std::ostream& out, std::ostream& err);

}  // namespace sculpt::replay
