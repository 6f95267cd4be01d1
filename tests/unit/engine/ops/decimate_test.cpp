// The decimation operator: fewer faces, no holes or flaps (invariants), border kept.

#include "engine/ops/decimate.h"

#include <gtest/gtest.h>

#include <cmath>

#include "engine/mesh/primitives.h"
#include "engine/ops/subdivide.h"
#include "support/sculpt_support.h"

namespace sculpt::engine {
namespace {

using test::mesh_is_valid;

FaceSet all_faces(AdaptiveMesh& am) {
  FaceSet s;
  s.reset(am);
  for (auto f : am.mesh().faces())
    if (!am.mesh().status(f).deleted()) s.insert(am, f);
  return s;
}

TEST(Decimate, CoarserDetailRemovesFacesWithoutHoles) {
  AdaptiveMesh am(make_icosphere(5));  // edges ~0.038
  const std::size_t before = am.n_live_faces();
  FaceSet d = all_faces(am);
  const DecimateStats s = decimate(am, d, 0.2f, DecimateOptions{});  // collapse below 0.06
  EXPECT_GT(s.edges_collapsed, 1000u);
  EXPECT_LT(am.n_live_faces(), before / 2);
  EXPECT_EQ(am.n_live_faces(), before - 2 * s.edges_collapsed);
  EXPECT_TRUE(mesh_is_valid(am, 2, true));
  // the surface stays on the sphere: collapses move vertices to edge midpoints
  for (auto v : am.mesh().vertices()) ASSERT_NEAR(am.mesh().point(v).norm(), 1.0f, 0.01f);
}

TEST(Decimate, NothingBelowTheThresholdNoCollapse) {
  AdaptiveMesh am(make_icosphere(3));  // edges ~0.15
  const auto fp = am.fingerprint();
  FaceSet d = all_faces(am);
  EXPECT_EQ(decimate(am, d, 0.1f, DecimateOptions{}).edges_collapsed, 0u);
  EXPECT_EQ(am.fingerprint(), fp);
}

TEST(Decimate, FreshSplitsAreNotUndone) {
  // a face just above the threshold splits 1:4; its children's edges (~d/2) stay well above
  // the collapse length (0.3 d)
  AdaptiveMesh am(make_icosphere(3));
  FaceSet d = all_faces(am);
  const float detail = 0.14f;
  subdivide(am, d, Vec3(0, 0, 0), 10.0f, detail, SubdivideOptions{});
  const std::size_t faces = am.n_live_faces();
  ASSERT_GT(faces, 1280u);
  FaceSet d2 = all_faces(am);
  EXPECT_EQ(decimate(am, d2, detail, DecimateOptions{}).edges_collapsed, 0u);
  EXPECT_EQ(am.n_live_faces(), faces);
}

TEST(Decimate, OpenPlaneKeepsItsBorder) {
  AdaptiveMesh am(make_plane(40, 40, 2.0f, 2.0f));
  FaceSet d = all_faces(am);
  decimate(am, d, 0.4f, DecimateOptions{});
  EXPECT_LT(am.n_live_faces(), 3200u);
  std::size_t border = 0;
  for (auto v : am.mesh().vertices()) {
    if (!am.mesh().is_boundary(v)) continue;
    ++border;
    const Vec3 p = am.mesh().point(v);
    ASSERT_TRUE(std::fabs(std::fabs(p[0]) - 1.0f) < 1e-6f ||
                std::fabs(std::fabs(p[1]) - 1.0f) < 1e-6f);
  }
  EXPECT_EQ(border, 160u);  // every border vertex survives
  EXPECT_TRUE(mesh_is_valid(am, 1, false));
}

}  // namespace
}  // namespace sculpt::engine
