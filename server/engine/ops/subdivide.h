#pragma once
// The subdivision operator, paper section 3.1 step 5: faces whose incircle radius exceeds
// the detail size are split 1:4 (Loop-style: every edge halved) with a conforming red-green
// closure of their neighbours, so there are no T-junctions. A face is split when its
// incircle radius exceeds that of an equilateral triangle of edge `detail` (d / (2 sqrt 3)).

#include <cstddef>
#include <utility>
#include <vector>

#include "engine/mesh/adaptive_mesh.h"
#include "engine/ops/domain.h"
#include "engine/ops/scratch.h"

namespace sculpt::engine {

struct SubdivideOptions {
  bool loop_edge_points =
      true;             // new points by the Loop edge mask 3/8,3/8,1/8,1/8 (else midpoints)
  int max_passes = 12;  // 1:4 levels per call; a face 2^12 times the detail converges over dabs
  std::size_t max_split_faces = 40000;  // per call; the rest converges over later dabs
  bool ball_only = false;               // check only domain faces meeting the ball, even in pass 1
};

struct SubdivideStats {
  std::size_t faces_split = 0;  // faces given a 1:4 split
  std::size_t edges_split = 0;
  std::size_t closure_faces = 0;  // neighbours split 1:2 to conform
  int passes = 0;
  bool converged = true;  // false when a budget stopped it
};

// Buffers subdivide reuses across calls (scratch.h): the faces each pass checks and splits,
// the edges it splits and their new points, and a flag per face for the faces split 1:4
// (grows to the mesh's face count).
struct SubdivideScratch {
  std::vector<FaceHandle> check, next_check, red, promoted, children;
  std::vector<std::pair<FaceHandle, float>> queue;  // neighbour, size of the face that split it
  std::vector<EdgeHandle> edges, connections;
  std::vector<Vec3> points;
  std::vector<std::pair<VertexHandle, Vec3>> new_vertices;
  PassStamps is_red;
};

// Splits the faces of `domain` that exceed `detail`, then the children that still exceed
// it while they meet the ball (center, radius), up to the budgets. New faces inside the
// domain are appended to it.
// When `changed` is given, every face the call split or created is appended to it, those
// of the conforming closure outside the domain included (the ring the relaxation may
// smooth next). Beyond the faces it creates, does not allocate once `scratch` is warm.
SubdivideStats subdivide(AdaptiveMesh& mesh, FaceSet& domain, const Vec3& center, float radius,
                         float detail, const SubdivideOptions& options, SubdivideScratch& scratch,
                         std::vector<FaceHandle>* changed = nullptr);

// The same with buffers of its own for the one call (tests, one-off calls).
SubdivideStats subdivide(AdaptiveMesh& mesh, FaceSet& domain, const Vec3& center, float radius,
                         float detail, const SubdivideOptions& options,
                         std::vector<FaceHandle>* changed = nullptr);

}  // namespace sculpt::engine
