#pragma once
// The engine's front door: one adaptive mesh, the strokes applied to it, and their history.
// A session (server/session) owns one Sculptor and calls it from a single strand; the
// offline `sculpt-server replay` drives it from a stroke file. Not thread-safe.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "engine/brush.h"
#include "engine/errors.h"
#include "engine/mesh/adaptive_mesh.h"
#include "engine/pipeline.h"

namespace sculpt::engine {

class History;

struct SculptorOptions {
  PipelineOptions pipeline;
  std::size_t history_budget_bytes = std::size_t{256} << 20;  // undo memory; oldest dropped
  std::size_t max_faces = 20'000'000;  // a dab that would pass this is refused
};

class Sculptor {
 public:
  explicit Sculptor(AdaptiveMesh mesh, SculptorOptions options = {});
  ~Sculptor();
  Sculptor(Sculptor&&) noexcept;
  Sculptor& operator=(Sculptor&&) noexcept;

  // Starts a stroke with `brush`. Fails (changing nothing) on invalid settings or while a
  // stroke is already open.
  Status begin_stroke(const BrushSettings& brush);

  // Applies one dab of the open stroke through the pipeline (paper section 3.1). Fails,
  // changing nothing, on invalid input or outside a stroke. A ray that misses the mesh is
  // not an error: `result->applied` is false and nothing changes.
  Status dab(const Dab& dab, DabResult* result = nullptr);

  // Closes the open stroke; it becomes one undo step.
  Status end_stroke();

  // Undo / redo whole strokes, restoring the mesh bit-identically. Fail outside a stroke
  // boundary or with nothing to undo / redo.
  Status undo();
  Status redo();

  bool in_stroke() const { return in_stroke_; }
  std::size_t undo_depth() const;
  std::size_t redo_depth() const;
  std::size_t history_bytes() const;

  const AdaptiveMesh& mesh() const { return mesh_; }
  AdaptiveMesh& mesh() { return mesh_; }
  const SculptorOptions& options() const { return options_; }

 private:
  Status validate(const BrushSettings& brush) const;
  Status validate(const Dab& dab) const;

  AdaptiveMesh mesh_;
  SculptorOptions options_;
  Pipeline pipeline_;
  std::unique_ptr<History> history_;
  BrushSettings brush_;
  bool in_stroke_ = false;
  StrokeState stroke_;
};

}  // namespace sculpt::engine
