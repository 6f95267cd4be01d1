#pragma once
// The engine's front door: one adaptive mesh, the strokes applied to it, and their history.
// A session (server/session) owns one Sculptor and calls it from a single strand; the
// offline `sculpt-server replay` drives it from a stroke file. Not thread-safe.

#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "engine/brush.h"
#include "engine/errors.h"
#include "engine/mesh/adaptive_mesh.h"
#include "engine/pipeline.h"

namespace sculpt::engine {

class History;

// Which open stroke an event belongs to: several strokes (one per participant of a session)
// may be open at once. Offline tools use the default key 0.
using StrokeKey = std::uint64_t;

struct SculptorOptions {
  PipelineOptions pipeline;
  std::size_t history_budget_bytes = std::size_t{256} << 20;  // undo memory; oldest dropped
  std::size_t max_mesh_faces = 20'000'000;  // a dab on a mesh above this is refused
};

class Sculptor {
 public:
  explicit Sculptor(AdaptiveMesh mesh, SculptorOptions options = {});
  ~Sculptor();
  Sculptor(Sculptor&&) noexcept;
  Sculptor& operator=(Sculptor&&) noexcept;

  // Starts stroke `key` with `brush`. Fails (changing nothing) on invalid settings or while
  // stroke `key` is already open. Strokes with other keys may be open at the same time: they
  // share one undo step, which closes when the last open stroke ends.
  Status begin_stroke(const BrushSettings& brush, StrokeKey key = 0);

  // Applies one dab of open stroke `key` through the pipeline (paper section 3.1). Fails,
  // changing nothing, on invalid input or when `key` has no open stroke. A ray that misses
  // the mesh is not an error: `result->applied` is false and nothing changes.
  Status dab(const Dab& dab, DabResult* result = nullptr, StrokeKey key = 0);

  // Closes stroke `key`; when no other stroke is open, the step becomes one undo step.
  Status end_stroke(StrokeKey key = 0);

  // Undo / redo whole steps (session-wide, whoever stroked), restoring the mesh
  // bit-identically. Fail while any stroke is open or with nothing to undo / redo.
  Status undo();
  Status redo();

  // Rebuilds the mesh from its exact mesh bytes (mesh_bytes.h: encode_mesh_bytes of
  // export_mesh()) and starts afresh from them: deleted elements gone, handles and chunks
  // renumbered, history dropped. This is the state a restart from those bytes reaches, so a
  // server that checkpoints this way and a restart from its checkpoint stay bit-identical.
  // Fails (changing nothing) while a stroke is open. `bytes` receives the mesh bytes.
  Status rebase(std::string* bytes = nullptr);

  bool in_stroke() const { return !open_.empty(); }
  bool in_stroke(StrokeKey key) const { return open_.count(key) != 0; }
  std::vector<StrokeKey> open_strokes() const;
  std::size_t undo_depth() const;
  std::size_t redo_depth() const;
  std::size_t history_bytes() const;

  const AdaptiveMesh& mesh() const { return mesh_; }
  AdaptiveMesh& mesh() { return mesh_; }
  const SculptorOptions& options() const { return options_; }

 private:
  struct OpenStroke {
    BrushSettings brush;
    StrokeState state;
  };

  Status validate(const BrushSettings& brush) const;
  Status validate(const Dab& dab, const BrushSettings& brush) const;

  AdaptiveMesh mesh_;
  SculptorOptions options_;
  Pipeline pipeline_;
  std::unique_ptr<History> history_;
  std::map<StrokeKey, OpenStroke> open_;  // ordered: iteration is deterministic
};

}  // namespace sculpt::engine
