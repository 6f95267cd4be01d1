#pragma once
// MemoryBudget: the server-wide memory budget (`--max-memory`, docs/server.md, "Budgets").
// Every session reports an estimate of what it holds (session_bytes()); when the sum plus
// what a request would add does not fit, the request is refused with RESOURCE_EXHAUSTED and
// changes nothing: a new session (its base mesh) and a dab that could refine past it (its
// brush area in detail cells, session/dab_cost.h, as new faces).
//
// The estimate, per session: faces (live and deleted, until a checkpoint drops the deleted)
// x kBytesPerFace, which covers the OpenMesh connectivity (three halfedges and half an edge
// per face, a vertex per two faces with its point and normal), the engine's per-face and
// per-vertex properties, the chunk index and the scratch buffers that grow with the mesh;
// plus the encoded chunks the session keeps for its recipients, plus its undo history.
// kBytesPerFace was measured as the process's RSS growth per face (docs/server.md gives
// the figures); the estimate leaves out what every process has (code, gRPC, the store's
// cache), which the budget's headroom must cover.
//
// Threading: any thread (atomics); fits() then add() is not a reservation (two creations
// racing may overshoot by one base mesh).

#include <atomic>
#include <cstddef>
#include <cstdint>

namespace sculpt::session {

class MemoryBudget {
 public:
  static constexpr std::uint64_t kBytesPerFace = 520;
  // New faces a dab may make per detail cell of its brush area (a face at the detail size
  // covers about two cells: its incircle radius is at most the detail size).
  static constexpr double kFacesPerCell = 0.5;

  // `max_bytes` 0: no limit.
  explicit MemoryBudget(std::uint64_t max_bytes) : max_bytes_(max_bytes) {}

  // The estimate of a session holding `faces` faces, `chunk_bytes` of encoded chunks and
  // `history_bytes` of undo history.
  static std::uint64_t session_bytes(std::size_t faces, std::size_t chunk_bytes,
                                     std::size_t history_bytes);
  // What a dab of `cells` detail cells may add at most.
  static std::uint64_t dab_growth_bytes(double cells);

  // True when `extra` bytes more than the sessions' estimates hold now fit the budget.
  bool fits(std::uint64_t extra) const;
  // A session's estimate went from `before` to `after` (0 before: new; 0 after: gone).
  void update(std::uint64_t before, std::uint64_t after);
  std::uint64_t used_bytes() const { return used_.load(std::memory_order_relaxed); }
  std::uint64_t max_bytes() const { return max_bytes_; }

 private:
  const std::uint64_t max_bytes_;
  std::atomic<std::uint64_t> used_{0};
};

}  // namespace sculpt::session
