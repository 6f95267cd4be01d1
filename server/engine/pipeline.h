#pragma once
// One dab through the operator pipeline of the paper (section 3.1):
//   1 sculpt domain  : faces with any part inside the brush sphere (big faces included)
//   2 subdiv. domain : sculpt domain + faces around poles within the 2-ring outside it
//   3 relax domain   : reuses 2
//   4 sculpt         : brush displacement with falloff
//   5 subdivide      : split faces whose incircle radius exceeds the detail size
//   (+) decimate     : collapse edges far below the detail size (the paper's future work)
//   (+) flip         : valence-equalizing edge flips
//   6 relax          : tangential Laplacian relaxation
// then normals of the touched vertices and the chunk partition are brought up to date.

#include <cstddef>
#include <vector>

#include "engine/brush.h"
#include "engine/mesh/adaptive_mesh.h"
#include "engine/ops/decimate.h"
#include "engine/ops/domain.h"
#include "engine/ops/flip.h"
#include "engine/ops/relax.h"
#include "engine/ops/sculpt.h"
#include "engine/ops/subdivide.h"

namespace sculpt::engine {

struct PipelineOptions {
  DomainOptions domain;
  SubdivideOptions subdivide;
  DecimateOptions decimate;
  FlipOptions flip;
  RelaxOptions relax;
  bool decimate_enabled = true;
  bool flip_enabled = true;
  bool relax_enabled = true;
};

// Wall time of each stage of one dab, milliseconds.
struct OperatorTimes {
  double pick_ms = 0, domain_ms = 0, sculpt_ms = 0, subdivide_ms = 0, decimate_ms = 0, flip_ms = 0,
         relax_ms = 0, normals_ms = 0, chunks_ms = 0;
  OperatorTimes& operator+=(const OperatorTimes& o);
};

struct BrushSphere {
  Vec3 center{0.0f};
  float radius_world = 0.0f;
};

struct DabResult {
  bool applied = false;              // false when a ray dab missed the mesh
  std::vector<BrushSphere> spheres;  // the brush spheres applied (one per symmetry copy)
  float detail_size_world = 0.0f;    // resolved target edge length
  std::size_t sculpt_faces = 0, domain_faces = 0;
  SculptStats sculpt;
  SubdivideStats subdivide;
  DecimateStats decimate;
  FlipStats flip;
  RelaxStats relax;
  OperatorTimes times;
  double total_ms = 0.0;
};

// What a stroke carries from dab to dab (previous position for Grab / Snake Hook, the
// region Grab holds, which grows by the vertices its refinement adds).
struct StrokeState {
  int dabs = 0;
  Vec3 previous_center[8];
  Vec3 previous_normal[8];
  GrabRegion grab[8];
};

// The operators' buffers (ops/scratch.h), reused from dab to dab.
struct OperatorScratch {
  SculptScratch sculpt;
  SubdivideScratch subdivide;
  FlipScratch flip;
  RelaxScratch relax;
};

class Pipeline {
 public:
  explicit Pipeline(PipelineOptions options = {}) : options_(std::move(options)) {}

  // Applies `dab` (already validated) with `brush`. Ray dabs are picked against the mesh.
  void apply(AdaptiveMesh& mesh, const BrushSettings& brush, const Dab& dab, StrokeState& stroke,
             DabResult& result);

  const PipelineOptions& options() const { return options_; }

 private:
  void refine(AdaptiveMesh& mesh, FaceSet& domain, const BrushSphere& sphere, float detail,
              DabResult& result);
  void absorb_closure(AdaptiveMesh& mesh, FaceSet& domain);
  void split_poles_in(AdaptiveMesh& mesh, FaceSet& domain, DabResult& result);
  bool coarse_core(const AdaptiveMesh& mesh, const Vec3& center, float radius, float detail);
  // Grab's sculpt step (sub-stepped, recaptured) and, with `topology`, its refinement.
  SculptStats drag_grab(AdaptiveMesh& mesh, const SculptInput& input, bool topology, float detail,
                        GrabRegion& region, DabResult& result);
  static BrushSphere select_grab_domain(AdaptiveMesh& mesh, const GrabRegion& region, float radius,
                                        FaceSet& domain);

  PipelineOptions options_;
  // scratch reused across dabs so the per-dab path does not allocate; one pipeline per
  // session (its Sculptor), so it is sized for that session's dabs and freed with it
  FaceSet sculpt_domain_, domain_;
  std::vector<FaceHandle> changed_;  // faces the last subdivide call split or created
  std::vector<FaceHandle> core_faces_;
  OperatorScratch scratch_;
};

}  // namespace sculpt::engine
