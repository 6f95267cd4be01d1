// The subdivision operator: incircle criterion met, conforming (no T-junctions: the
// invariant check fails on any), Loop edge points, big faces refined, borders kept.

#include "engine/ops/subdivide.h"

#include <gtest/gtest.h>

#include <cmath>

#include "engine/mesh/geometry.h"
#include "engine/mesh/primitives.h"
#include "support/sculpt_support.h"

namespace sculpt::engine {
namespace {

using test::mesh_is_valid;

FaceSet all_faces(AdaptiveMesh& am) {
  FaceSet s;
  s.reset(am);
  for (auto f : am.mesh().faces()) s.insert(am, f);
  return s;
}

float face_incircle(const TriMesh& m, FaceHandle f) {
  Vec3 p[3];
  int i = 0;
  for (auto v : m.fv_range(f)) p[i++] = m.point(v);
  return incircle_radius(p[0], p[1], p[2]);
}

TEST(Subdivide, OnePassIsARegularOneToFourSplit) {
  // icosphere(0) faces have incircle ~0.30; a detail just below splits each exactly once
  AdaptiveMesh am(make_icosphere(0));
  FaceSet d = all_faces(am);
  const float r = face_incircle(am.mesh(), FaceHandle(0));
  const float detail = r * 2.0f * kSqrt3 * 0.99f;  // threshold just under r
  SubdivideOptions o;
  o.loop_edge_points = false;
  o.max_passes = 1;
  const SubdivideStats s = subdivide(am, d, Vec3(0, 0, 0), 10.0f, detail, o);
  EXPECT_EQ(s.faces_split, 20u);
  EXPECT_EQ(s.edges_split, 30u);
  EXPECT_EQ(s.closure_faces, 0u);
  EXPECT_EQ(am.n_live_faces(), 80u);  // labelled regression: 1:4 of 20
  // 1:4 structure: the 12 old vertices keep valence 5, the 30 new ones have valence 6
  for (auto v : am.mesh().vertices())
    EXPECT_EQ(am.mesh().valence(v), v.idx() < 12 ? 5u : 6u) << v.idx();
  EXPECT_TRUE(mesh_is_valid(am, 2, true));
}

TEST(Subdivide, MidpointsLieOnTheOldEdgesAndLoopPointsDoNot) {
  for (bool loop : {false, true}) {
    AdaptiveMesh am(make_icosphere(0));
    const TriMesh before = am.mesh();
    FaceSet d = all_faces(am);
    SubdivideOptions o;
    o.loop_edge_points = loop;
    o.max_passes = 1;
    subdivide(am, d, Vec3(0, 0, 0), 10.0f, 0.5f, o);
    // each new vertex sits at 3/8 (a + b) + 1/8 (c + d) or at the midpoint of an old edge
    float max_gap = 0.0f;
    for (auto e : before.edges()) {
      const auto h = before.halfedge_handle(e, 0);
      const Vec3 mid =
          (before.point(before.from_vertex_handle(h)) + before.point(before.to_vertex_handle(h))) *
          0.5f;
      float best = 1e9f;
      for (auto v : am.mesh().vertices())
        if (v.idx() >= 12) best = std::min(best, (am.mesh().point(v) - mid).norm());
      max_gap = std::max(max_gap, best);
    }
    if (loop) {
      EXPECT_GT(max_gap, 0.01f);
    } else {
      EXPECT_LT(max_gap, 1e-6f);
    }
  }
}

TEST(Subdivide, EveryDomainFaceEndsWithinTheDetailSize) {
  AdaptiveMesh am(make_icosphere(2));
  FaceSet d = all_faces(am);
  const float detail = 0.05f;
  const SubdivideStats s = subdivide(am, d, Vec3(0, 0, 0), 10.0f, detail, SubdivideOptions{});
  EXPECT_TRUE(s.converged);
  EXPECT_GE(s.passes, 2);
  const float t = incircle_threshold(detail);
  for (auto f : am.mesh().faces()) ASSERT_LE(face_incircle(am.mesh(), f), t * 1.0001f);
  EXPECT_TRUE(mesh_is_valid(am, 2, true));
}

// Why the cube: a face 20x the brush radius with every vertex outside the ball must still
// be refined under the brush (paper section 3.1, figure 9).
TEST(Subdivide, BigCubeFaceUnderASmallBrushIsRefined) {
  AdaptiveMesh am(make_cube(1.0f));
  const Vec3 c(0.5f, -0.1f, 1.0f);  // 0.28 from either diagonal of the +z face
  const float radius = 0.1f, detail = 0.02f;
  FaceSet d;
  select_sculpt_domain(am, c, radius, d);
  ASSERT_EQ(d.faces.size(), 1u);
  SubdivideOptions o;
  o.loop_edge_points = false;  // Loop points would round the cube's rim and lower the face
  const SubdivideStats s = subdivide(am, d, c, radius, detail, o);
  EXPECT_TRUE(s.converged);
  std::vector<FaceHandle> under;
  am.faces_in_sphere(c, radius, under);
  ASSERT_GT(under.size(), 50u);
  const float t = incircle_threshold(detail);
  for (auto f : under) ASSERT_LE(face_incircle(am.mesh(), f), t * 1.0001f) << f.idx();
  // refinement stays near the brush: far corners of the face keep their big triangles
  EXPECT_LT(am.n_live_faces(), 6000u);
  EXPECT_TRUE(mesh_is_valid(am, 2, true));
}

TEST(Subdivide, BudgetStopsAndLaterCallsConverge) {
  AdaptiveMesh am(make_cube(1.0f));
  const Vec3 c(0.0f, 0.0f, 1.0f);
  SubdivideOptions o;
  o.max_split_faces = 50;
  int calls = 0;
  SubdivideStats s;
  do {
    FaceSet d;
    select_sculpt_domain(am, c, 0.2f, d);
    s = subdivide(am, d, c, 0.2f, 0.01f, o);
    // the budget, plus the closure promotions it forces (those for grading and shape are
    // capped at twice the budget plus 64, those for conformity are few)
    ASSERT_LE(s.faces_split, 4 * 50u + 64u);
    ASSERT_TRUE(mesh_is_valid(am, 2, true));
  } while (!s.converged && ++calls < 500);
  EXPECT_TRUE(s.converged);
  EXPECT_GT(calls, 3);
}

TEST(Subdivide, OpenPlaneKeepsItsBorder) {
  AdaptiveMesh am(make_plane(4, 4, 2.0f, 2.0f));
  FaceSet d = all_faces(am);
  subdivide(am, d, Vec3(0, 0, 0), 10.0f, 0.1f, SubdivideOptions{});
  std::size_t boundary_vertices = 0;
  for (auto v : am.mesh().vertices()) {
    const Vec3 p = am.mesh().point(v);
    ASSERT_FLOAT_EQ(p[2], 0.0f);
    if (!am.mesh().is_boundary(v)) continue;
    ++boundary_vertices;
    // a border vertex stays on the square's border
    const bool on_border =
        std::fabs(std::fabs(p[0]) - 1.0f) < 1e-6f || std::fabs(std::fabs(p[1]) - 1.0f) < 1e-6f;
    ASSERT_TRUE(on_border) << p;
  }
  EXPECT_GT(boundary_vertices, 16u);
  EXPECT_TRUE(mesh_is_valid(am, 1, false));
}

TEST(Subdivide, TorusKeepsEulerZero) {
  AdaptiveMesh am(make_torus(24, 12, 1.0f, 0.35f));
  FaceSet d;
  select_sculpt_domain(am, Vec3(1.35f, 0, 0), 0.3f, d);
  subdivide(am, d, Vec3(1.35f, 0, 0), 0.3f, 0.03f, SubdivideOptions{});
  EXPECT_TRUE(mesh_is_valid(am, 0, true));
}

// Faces away from the domain and its one-face closure ring are bit-identical.
TEST(Subdivide, FacesFarFromTheDomainAreUntouched) {
  AdaptiveMesh am(make_icosphere(4));
  const TriMesh before = am.mesh();
  const Vec3 c(0, 0, 1);
  FaceSet d;
  select_sculpt_domain(am, c, 0.15f, d);
  subdivide(am, d, c, 0.15f, 0.01f, SubdivideOptions{});
  std::size_t checked = 0;
  for (auto f : before.faces()) {
    bool far = true;
    for (auto v : before.fv_range(f)) far = far && (before.point(v) - c).norm() > 0.5f;
    if (!far) continue;
    ++checked;
    ASSERT_FALSE(am.mesh().status(f).deleted());
    auto a = before.cfv_begin(f);
    auto b = am.mesh().cfv_begin(f);
    for (int i = 0; i < 3; ++i, ++a, ++b) {
      ASSERT_EQ(*a, *b);
      ASSERT_EQ(before.point(*a), am.mesh().point(*b));
    }
  }
  EXPECT_GT(checked, 4000u);
}

}  // namespace
}  // namespace sculpt::engine
