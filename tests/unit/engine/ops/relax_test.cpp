// The relaxation operator: tangential only, so a sphere stays a sphere and a plane stays
// flat, while triangle shapes improve.

#include "engine/ops/relax.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "engine/mesh/geometry.h"
#include "engine/mesh/primitives.h"
#include "support/sculpt_support.h"

namespace sculpt::engine {
namespace {

FaceSet all_faces(AdaptiveMesh& am) {
  FaceSet s;
  s.reset(am);
  for (auto f : am.mesh().faces()) s.insert(am, f);
  return s;
}

float worst_min_angle(const TriMesh& m) {
  float worst = 10.0f;
  for (auto f : m.faces()) {
    Vec3 p[3];
    int i = 0;
    for (auto v : m.fv_range(f)) p[i++] = m.point(v);
    worst = std::min(worst, min_angle(p[0], p[1], p[2]));
  }
  return worst;
}

// An icosphere whose vertices are moved by up to `amplitude` per axis and put back on the
// unit sphere: the same shape with uneven triangles.
TriMesh jittered_icosphere(int level, float amplitude, unsigned seed) {
  TriMesh m = make_icosphere(level);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-amplitude, amplitude);
  for (auto v : m.vertices()) {
    Vec3 p = m.point(v) + Vec3(u(rng), u(rng), u(rng));
    m.set_point(v, p / p.norm());
  }
  return m;
}

TEST(Relax, SphereVerticesStayOnTheSphere) {
  // jitter an icosphere tangentially, then relax: the shape must not shrink
  AdaptiveMesh am(jittered_icosphere(4, 0.01f, 3));
  const float angle_before = worst_min_angle(am.mesh());
  FaceSet d = all_faces(am);
  RelaxOptions o;
  o.iterations = 20;
  const RelaxStats s = relax(am, d, 10.0f, o);
  // every vertex moves at first; settled ones stop moving in later iterations
  EXPECT_GE(s.vertices_moved, 2562u);
  EXPECT_LT(s.vertices_moved, 20u * 2562u);
  // tolerance: the tangential step is second order in the edge length (~0.077): < 2e-3
  for (auto v : am.mesh().vertices()) ASSERT_NEAR(am.mesh().point(v).norm(), 1.0f, 2e-3f);
  EXPECT_GT(worst_min_angle(am.mesh()), angle_before);
}

TEST(Relax, PlaneStaysFlatAndBorderStays) {
  TriMesh m = make_plane(20, 20, 2.0f, 2.0f);
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-0.02f, 0.02f);
  for (auto v : m.vertices()) {
    if (m.is_boundary(v)) continue;
    m.set_point(v, m.point(v) + Vec3(u(rng), u(rng), 0.0f));
  }
  AdaptiveMesh am(std::move(m));
  const TriMesh before = am.mesh();
  FaceSet d = all_faces(am);
  relax(am, d, 10.0f, RelaxOptions{});
  for (auto v : am.mesh().vertices()) {
    ASSERT_EQ(am.mesh().point(v)[2], 0.0f);
    if (am.mesh().is_boundary(v)) {
      ASSERT_EQ(am.mesh().point(v), before.point(v));
    }
  }
}

TEST(Relax, OnlyInteriorVerticesOfTheDomainMove) {
  AdaptiveMesh am(make_icosphere(4));
  const TriMesh before = am.mesh();
  FaceSet d;
  select_sculpt_domain(am, Vec3(0, 0, 1), 0.2f, d);
  std::vector<VertexHandle> inner;
  interior_vertices(am, d, inner);
  std::sort(inner.begin(), inner.end());
  relax(am, d, 10.0f, RelaxOptions{});
  std::size_t moved = 0;
  for (auto v : am.mesh().vertices()) {
    const bool is_inner = std::binary_search(inner.begin(), inner.end(), v);
    if (!is_inner) {
      ASSERT_EQ(am.mesh().point(v), before.point(v)) << v.idx();
    }
    moved += am.mesh().point(v) != before.point(v) ? 1 : 0;
  }
  EXPECT_GT(moved, 0u);
}

// Relaxation never grows a face past the detail size: a face within it stays within it.
TEST(Relax, NeverUndoesTheLevelOfDetail) {
  AdaptiveMesh am(jittered_icosphere(4, 0.02f, 11));
  // a detail size just above most faces: the jittered big ones exceed it, the rest do not
  const float detail = 0.085f, t = incircle_threshold(detail);
  std::vector<bool> within(am.mesh().n_faces());
  for (auto f : am.mesh().faces()) {
    Vec3 p[3];
    int i = 0;
    for (auto v : am.mesh().fv_range(f)) p[i++] = am.mesh().point(v);
    within[static_cast<std::size_t>(f.idx())] = incircle_radius(p[0], p[1], p[2]) <= t;
  }
  FaceSet d = all_faces(am);
  RelaxOptions o;
  o.iterations = 10;
  EXPECT_GT(relax(am, d, detail, o).vertices_moved, 1000u);
  for (auto f : am.mesh().faces()) {
    if (!within[static_cast<std::size_t>(f.idx())]) continue;
    Vec3 p[3];
    int i = 0;
    for (auto v : am.mesh().fv_range(f)) p[i++] = am.mesh().point(v);
    ASSERT_LE(incircle_radius(p[0], p[1], p[2]), t) << f.idx();
  }
}

}  // namespace
}  // namespace sculpt::engine
