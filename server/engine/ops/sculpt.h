#pragma once
// The sculpt operator (paper section 3, figure 3): moves vertices inside the brush ball;
// never changes topology.

#include <cstddef>
#include <utility>
#include <vector>

#include "engine/brush.h"
#include "engine/mesh/adaptive_mesh.h"
#include "engine/ops/domain.h"

namespace sculpt::engine {

// Smooth falloff over the ball: 1 at the centre, 0 at the rim, zero slope at both ends
// (1 - smoothstep). `t` is distance / radius.
inline float brush_falloff(float t) {
  if (t >= 1.0f) return 0.0f;
  if (t <= 0.0f) return 1.0f;
  return 1.0f - t * t * (3.0f - 2.0f * t);
}

// Snake Hook's falloff: 1 over the inner half of the ball, then brush_falloff over the rim
// half, so the core of a pull moves whole and the pull keeps its thickness.
inline float snake_hook_falloff(float t) { return brush_falloff(2.0f * t - 1.0f); }

// Displacement scale: a Draw dab of strength s and pressure p moves the vertex at the
// centre by kDrawDepth * radius * s * p along the area normal.
inline constexpr float kDrawDepth = 0.1f;

// The region Grab holds through a stroke: the vertices inside the ball at its first dab and
// their falloff weights.
struct GrabRegion {
  std::vector<VertexHandle> vertices;  // ascending by handle
  std::vector<float> weights;
  Vec3 anchor{0.0f};  // the brush point where it was captured (the pipeline keeps it)
};

// After refinement added vertices [first_new_vertex, n_vertices) to the mesh, gives each new
// vertex next to the region a weight (the mean over its 1-ring, 0 for vertices outside the
// region), in ascending handle order, so the surface refined inside the grabbed region
// keeps following the drag. Keeps `grab.vertices` ascending. Cost: the new vertices' rings.
void extend_grab_region(const AdaptiveMesh& mesh, GrabRegion& grab, int first_new_vertex);

// One brush application.
struct SculptInput {
  Vec3 center{0.0f};
  Vec3 normal{0.0f};           // the dab's surface normal (fallback for the area normal)
  Vec3 previous_center{0.0f};  // centre of the stroke's previous dab (Grab, Snake Hook)
  bool has_previous = false;
  float radius_world = 0.1f;
  float strength = 0.5f;  // 0..1, times pressure
  bool invert = false;
};

struct SculptStats {
  std::size_t vertices_moved = 0;
};

// Buffers sculpt reuses across calls (ops/scratch.h): the vertices in the ball, their
// pending moves, and for the fold and crossing guards the vertices that fail and the faces
// around the moved ones.
struct SculptScratch {
  // a vertex inside the brush ball and its falloff there, brush_falloff(distance / radius)
  struct Affected {
    VertexHandle v;
    float falloff = 0.0f;
  };
  // a pending move: the vertex, where it goes, and the guard's state for it
  struct Move {
    VertexHandle v;
    Vec3 target{0.0f};
    Vec3 from{0.0f};      // position before the dab
    float scale = 1.0f;   // share of the step applied, after the fold guard
    int pulled_in = -1;   // the guard round that last pulled it back
    bool checked = true;  // its faces passed the fold check before the dab
  };
  std::vector<Affected> affected;
  std::vector<Move> moves;
  std::vector<VertexHandle> failing;
  std::vector<FaceHandle> moved_faces;
  std::vector<std::pair<FaceHandle, FaceHandle>> pairs, crossed_before;
  CrossingScratch crossing;
};

// Moves the vertices of `domain` (the sculpt domain) that lie inside the ball, per
// `tool`. Grab uses and fills `grab` (captured at the first dab of a stroke).
//
// The affected vertices are the vertices of `domain.faces` whose distance d to the ball
// centre is < r = input.radius_world, each with falloff f = brush_falloff(d / r) and weight
// w = f * input.strength. Every target position is computed from the old positions first
// and then applied in ascending handle order (Jacobi; see the guard below), so the result
// does not depend on domain order and the same input gives bit-identical positions. Uses
// mesh().normal(v), which the caller keeps current at the start of each dab.
//   N   area normal: the f-weighted sum of the affected vertex normals, normalized; if it
//       is zero, input.normal normalized (if that is zero too, N = 0).
//   C   area centre: the f-weighted centroid of the affected vertices.
//   s   -1 with input.invert, else +1;  c = input.center;  D = kDrawDepth * r.
// Per tool, for an affected vertex p with own normal n:
//   Draw      p += s * N * D * w
//   Inflate   p += s * n * D * w
//   Clay      plane through C + s * D * N with normal N; h = dot(p - plane point, N);
//             vertices with s * h < 0 (below it; above it when inverted) move by -N * h * w,
//             toward the plane and never past it (w <= 1).
//   Flatten   h = dot(p - C, N);  p -= s * N * h * w (inverted: pushed away from the plane)
//   Smooth    p += clamp(w, 0, 1) * (q - p), q = centroid of the 1-ring (a boundary vertex
//             uses only its two boundary neighbours). Inverted it enhances detail:
//             p -= 0.25 * clamp(w, 0, 1) * n * dot(q - p, n); boundary vertices stay put.
//   Pinch     p += s * 0.5 * w * T(c - p), T(x) = x - N * dot(x, N) (tangential part)
//   Crease    p += -s * N * D * w^2 + 0.5 * w * T(c - p): carves inward (raises when
//             inverted) and always pinches toward the centre.
//   Grab      when !input.has_previous or `grab` is empty: clears `grab`, captures the
//             affected vertices and their weights f * min(1, 2 * strength) (the core of
//             the region follows the cursor at strength 0.5 and above), moves nothing. Otherwise
//             moves every captured vertex that is still live by (c - input.previous_center) *
//             weight; the ball and `domain` are not consulted. (The pipeline refines the region
//             after each move and adds its new vertices with extend_grab_region.)
//   SnakeHook when !input.has_previous: nothing. Otherwise the affected vertices are taken
//             around input.previous_center instead (so `domain` must be the sculpt domain
//             selected around the PREVIOUS centre). With delta = c - previous_center split
//             into its part along N (pull) and the rest (drag), each moves by
//             pull * min(1, 2 * strength) * snake_hook_falloff(distance to previous_center
//             / r) + drag * w: the core follows the cursor away from the surface, so a pull
//             reaches as far as the stroke goes, and drags along the surface as Grab does.
// Every target is applied at once; then each moved vertex whose faces fold or flatten in
// that final configuration (AdaptiveMesh::move_keeps_surface) is pulled back toward where it
// was together with its moved 1-ring, halving their steps up to six times and then undoing
// them, until every moved vertex passes. A smooth displacement field passes whole whatever
// its size against the edges; a drag much longer than the brush (Grab) is held back where it
// would fold, smoothly. A vertex whose faces failed the check before the dab is not held.
// A radius that is not positive and finite moves nothing. Returns the number of vertices
// whose position changed. Does not allocate once `scratch` is warm.
SculptStats sculpt(AdaptiveMesh& mesh, const FaceSet& domain, BrushTool tool,
                   const SculptInput& input, GrabRegion& grab, SculptScratch& scratch);

// The same with buffers of its own for the one call (tests, one-off calls).
SculptStats sculpt(AdaptiveMesh& mesh, const FaceSet& domain, BrushTool tool,
                   const SculptInput& input, GrabRegion& grab);

}  // namespace sculpt::engine
