#pragma once
// The mesh invariant check: run after every change in the randomized tests (STYLE.md,
// "Tests") and on every imported mesh. It reads the OpenMesh arrays directly and never
// trusts a handle before range-checking it, so a corrupted mesh yields a report, not a
// crash.

#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include "engine/mesh/trimesh.h"

namespace sculpt::engine {

struct InvariantOptions {
  // a live face with area below this is degenerate (model units squared)
  double min_area = 1e-12;
  // a live face whose smallest angle is below this is degenerate; 0 disables the angle test
  double min_angle_rad = 0.0;
  // two faces across an edge whose unit normals have dot below this are folded: -0.9 means
  // a flap turned back onto its neighbour (about 154 degrees of dihedral turn)
  double fold_dot = -0.9;
  // when set, V - E + F of the live elements must equal this (2 for a sphere, 0 for a torus)
  std::optional<long> expected_euler;
  // when true, any boundary edge is a problem
  bool expect_closed = false;
  // when true, pairs of faces that pass through each other are a problem (the costly
  // count_intersecting_pairs of surface_quality.h, min_area as above); it runs only when the
  // links are sound (no broken_links, deleted_*_referenced or non_triangles)
  bool check_self_intersections = false;
};

struct InvariantReport {
  bool ok = true;                     // true iff `problems` is empty
  std::vector<std::string> problems;  // human readable, the first kMaxProblems found
  std::size_t n_problems = 0;         // every problem found, including those not listed

  // live element counts and their Euler characteristic V - E + F
  std::size_t n_vertices = 0, n_edges = 0, n_faces = 0;
  long euler_characteristic = 0;

  // counters keep counting after `problems` is full
  std::size_t broken_links = 0;                 // next/prev/face/vertex pointers disagree
  std::size_t deleted_faces_referenced = 0;     // live halfedges naming a deleted/invalid face
  std::size_t deleted_elements_referenced = 0;  // ... naming a deleted vertex/halfedge
  std::size_t non_triangles = 0;                // live faces whose loop is not 3 halfedges
  std::size_t non_manifold_edges = 0;           // vertex pairs joined by more than one edge
  std::size_t non_manifold_vertices = 0;        // incident faces do not form one fan
  std::size_t isolated_vertices = 0;            // live vertices with no edge
  std::size_t duplicate_faces = 0;              // faces with the same three vertices as another
  std::size_t degenerate_faces = 0;             // below min_area or min_angle_rad
  std::size_t non_finite_vertices = 0;          // NaN or infinite coordinates
  std::size_t folded_edges = 0;                 // interior edges with normal dot < fold_dot
  std::size_t boundary_edges = 0;               // live edges with one face (not a problem
                                                // unless expect_closed)
  std::size_t intersecting_pairs = 0;           // faces passing through each other (counted
                                                // only with check_self_intersections)

  // information, never a problem: interior edges whose faces' unit normals are more than
  // 30 / 60 / 90 degrees apart, and the largest such angle (surface_quality.h, BendTally);
  // degenerate faces' edges are left out
  std::size_t bends_over_30 = 0, bends_over_60 = 0, bends_over_90 = 0;
  double max_bend_deg = 0.0;

  static constexpr std::size_t kMaxProblems = 20;

  // One line: "ok: V=642 E=1920 F=1280 chi=2 boundary=0", or the problem count followed
  // by the listed problems separated by "; ".
  std::string summary() const;
};

// Checks the live part of `mesh` (elements with status().deleted() are skipped):
// - every live face is a triangle of 3 distinct live vertices, its halfedges name it;
// - halfedge links are consistent (prev(next(h)) == h, next keeps the face, from/to
//   vertices chain, no live element references a deleted or out-of-range one);
// - 2-manifold: no two edges join the same vertex pair, and the faces around each vertex
//   form a single fan (the rotation around the vertex reaches every outgoing halfedge and
//   at most one of them is a boundary halfedge); no isolated vertices;
// - no duplicate faces (same vertex triple);
// - geometry: finite coordinates, no degenerate faces, no folded edge pairs;
// - topology: Euler characteristic and boundary against the options;
// - with check_self_intersections: no two faces intersect (surface_quality.h's rules: faces
//   sharing an edge are exempt, faces sharing one vertex may meet only there).
// It also counts the bends of the interior edges (information, not problems).
// Precondition: `mesh` has the status attributes of trimesh.h (it always does).
// Cost: O(V + E + F) time and memory (a level-8 icosphere, 1.3M faces: about 0.2 s in
// Release); check_self_intersections adds O(F log F) (about 1.7 s more at 1.3M faces).
InvariantReport check_invariants(const TriMesh& mesh, const InvariantOptions& opts = {});

}  // namespace sculpt::engine
