#pragma once
// The groove a Draw stroke should leave on a plane or a sphere, and how far a mesh is from it.
//
// A Draw dab of radius r, strength s and pressure p raises the surface at distance d from its
// centre by kDrawDepth * r * s * p * brush_falloff(d / r) along the area normal (lowers it
// when inverted), and dabs add. On a flat or spherical base the area normal is the base's
// normal, so the sum over the dabs is the height field the brush's falloff predicts: a
// crumpled, torn or held-back groove shows up as heights off that field, whatever the
// triangles' own shape.

#include <cstdint>
#include <optional>
#include <vector>

#include "engine/mesh/trimesh.h"

namespace sculpt::replay {

// The unsculpted surface, when the base is one: a plane through `point` with unit `normal`,
// or a sphere around `point` of `radius` whose vertices all lie on it (an icosphere).
struct ProfileBase {
  enum class Kind { kPlane, kSphere };
  Kind kind = Kind::kPlane;
  engine::Vec3 point{0.0f};
  engine::Vec3 normal{0.0f, 0.0f, 1.0f};  // kPlane
  float radius = 0.0f;                    // kSphere
};

// The plane or sphere every vertex of `base` lies on (to 1e-5 of its bounding-box diagonal),
// or nothing. A sphere is fitted around the vertices' centroid, and its every face must face
// away from it (within 20 degrees), which a cube's do not.
std::optional<ProfileBase> detect_profile_base(const engine::TriMesh& base);

// One applied Draw dab (each mirrored copy is a dab of its own).
struct DrawDab {
  engine::Vec3 center{0.0f};
  float radius = 0.0f;
  float height = 0.0f;  // signed: kDrawDepth * radius * strength * pressure, negative inverted
};

struct ProfileError {
  std::uint64_t vertices = 0;  // measured
  double peak_height = 0.0;    // largest |predicted height| over them
  double max_error = 0.0;      // largest |height - predicted height|
  double rms_error = 0.0;
};

// Measures every distinct vertex of `faces` (faces of `result`, the base sculpted by
// `dabs`, in the order they were applied): its height over the base (along the plane's
// normal, or radially) against the height the dabs predict at its foot point on the base. On a
// sphere the base's flat faces lie inside it, and refinement may put new points anywhere from the
// flat face to the sphere: heights from the flat face (`base`, the unsculpted mesh, read along the
// radius) up to the sphere count as exact, so the icosphere's own faceting is not an error.
ProfileError measure_draw_profile(const engine::TriMesh& base, const ProfileBase& surface,
                                  const engine::TriMesh& result,
                                  const std::vector<engine::FaceHandle>& faces,
                                  const std::vector<DrawDab>& dabs);

}  // namespace sculpt::replay
