#include "engine/mesh/primitives.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "engine/mesh/geometry.h"
#include "engine/mesh/invariants.h"

namespace sculpt::engine {
namespace {

// Every face's normal points away from `inside` (the shape is star-shaped around it).
void expect_outward(const TriMesh& mesh, const Vec3& inside) {
  for (const auto f : mesh.faces()) {
    auto it = mesh.cfv_iter(f);
    const Vec3 a = mesh.point(*it), b = mesh.point(*++it), c = mesh.point(*++it);
    const Vec3 n = area_vector(a, b, c);
    EXPECT_GT(OpenMesh::dot(n, (a + b + c) / 3.0f - inside), 0.0f) << "face " << f.idx();
  }
}

InvariantOptions closed_with_euler(long chi) {
  InvariantOptions o;
  o.expect_closed = true;
  o.expected_euler = chi;
  return o;
}

TEST(Icosphere, CountsFollowTheSubdivisionLevel) {
  for (int n = 0; n <= 4; ++n) {
    const TriMesh mesh = make_icosphere(n);
    const std::size_t scale = std::size_t{1} << (2 * n);  // 4^n
    EXPECT_EQ(mesh.n_faces(), 20 * scale) << "level " << n;
    EXPECT_EQ(mesh.n_edges(), 30 * scale) << "level " << n;
    EXPECT_EQ(mesh.n_vertices(), 10 * scale + 2) << "level " << n;
  }
  // labelled regression: the level the brief names
  const TriMesh l3 = make_icosphere(3);
  EXPECT_EQ(l3.n_vertices(), 642u);
  EXPECT_EQ(l3.n_edges(), 1920u);
  EXPECT_EQ(l3.n_faces(), 1280u);
}

TEST(Icosphere, IsAClosedManifoldSphereWithChi2) {
  for (int n = 0; n <= 4; ++n) {
    const InvariantReport r = check_invariants(make_icosphere(n), closed_with_euler(2));
    EXPECT_TRUE(r.ok) << "level " << n << ": " << r.summary();
    EXPECT_EQ(r.euler_characteristic, 2);
    EXPECT_EQ(r.boundary_edges, 0u);
  }
}

TEST(Icosphere, EveryVertexLiesOnTheSphere) {
  const float radius = 2.5f;
  const Vec3 center(1.0f, -2.0f, 0.5f);
  for (int n = 0; n <= 4; ++n) {
    const TriMesh mesh = make_icosphere(n, radius, center);
    for (const auto v : mesh.vertices()) {
      const Vec3 d = mesh.point(v) - center;
      const double dist =
          std::sqrt(double{d[0]} * d[0] + double{d[1]} * d[1] + double{d[2]} * d[2]);
      EXPECT_NEAR(dist / radius, 1.0, 1e-6) << "level " << n << " vertex " << v.idx();
    }
  }
}

TEST(Icosphere, FacesAreCounterClockwiseSeenFromOutside) {
  const Vec3 center(3.0f, 0.0f, -1.0f);
  for (int n = 0; n <= 3; ++n) expect_outward(make_icosphere(n, 1.0f, center), center);
}

TEST(Icosphere, IsDeterministic) {
  const TriMesh a = make_icosphere(4), b = make_icosphere(4);
  ASSERT_EQ(a.n_vertices(), b.n_vertices());
  for (const auto v : a.vertices())
    EXPECT_EQ(std::memcmp(a.point(v).data(), b.point(v).data(), sizeof(Vec3)), 0);
  for (const auto f : a.faces()) {
    auto ia = a.cfv_iter(f);
    auto ib = b.cfv_iter(f);
    for (int k = 0; k < 3; ++k, ++ia, ++ib) EXPECT_EQ(ia->idx(), ib->idx());
  }
}

TEST(Icosphere, FacesAreNearlyUniform) {
  // the 1:4 split of projected midpoints keeps triangles well shaped
  const TriMesh mesh = make_icosphere(4);
  for (const auto f : mesh.faces()) {
    auto it = mesh.cfv_iter(f);
    const Vec3 a = mesh.point(*it), b = mesh.point(*++it), c = mesh.point(*++it);
    EXPECT_GT(min_angle(a, b, c), 0.8f);  // about 46 degrees; equilateral is 60
  }
}

TEST(Icosphere, NegativeLevelIsClampedToTheIcosahedron) {
  EXPECT_EQ(make_icosphere(-3).n_faces(), 20u);
}

TEST(Cube, IsClosedWithTwelveOutwardTriangles) {
  const Vec3 center(0.5f, 0.5f, -4.0f);
  const TriMesh mesh = make_cube(2.0f, center);
  EXPECT_EQ(mesh.n_vertices(), 8u);
  EXPECT_EQ(mesh.n_edges(), 18u);
  EXPECT_EQ(mesh.n_faces(), 12u);
  const InvariantReport r = check_invariants(mesh, closed_with_euler(2));
  EXPECT_TRUE(r.ok) << r.summary();
  expect_outward(mesh, center);
  for (const auto v : mesh.vertices()) {
    const Vec3 d = mesh.point(v) - center;
    for (int i = 0; i < 3; ++i) EXPECT_FLOAT_EQ(std::fabs(d[i]), 2.0f);
    EXPECT_EQ(mesh.normal(v), Vec3(0.0f)) << "normals are defined (zero) until computed";
  }
}

TEST(Plane, IsAnOpenGridFacingPlusZ) {
  const int cx = 5, cy = 3;
  const TriMesh mesh = make_plane(cx, cy, 10.0f, 6.0f);
  EXPECT_EQ(mesh.n_vertices(), std::size_t((cx + 1) * (cy + 1)));
  EXPECT_EQ(mesh.n_faces(), std::size_t(2 * cx * cy));
  InvariantOptions o;
  o.expected_euler = 1;
  const InvariantReport r = check_invariants(mesh, o);
  EXPECT_TRUE(r.ok) << r.summary();
  EXPECT_EQ(r.euler_characteristic, 1);
  EXPECT_EQ(r.boundary_edges, std::size_t(2 * (cx + cy)));
  for (const auto f : mesh.faces()) {
    auto it = mesh.cfv_iter(f);
    const Vec3 a = mesh.point(*it), b = mesh.point(*++it), c = mesh.point(*++it);
    const Vec3 n = area_vector(a, b, c);
    EXPECT_GT(n[2], 0.0f);
    EXPECT_FLOAT_EQ(n.norm() / 2.0f, 2.0f * 2.0f / 2.0f);  // cells are 2 x 2, halved
  }
  for (const auto v : mesh.vertices()) {
    const Vec3 p = mesh.point(v);
    EXPECT_EQ(p[2], 0.0f);
    EXPECT_LE(std::fabs(p[0]), 5.0f);
    EXPECT_LE(std::fabs(p[1]), 3.0f);
  }
}

TEST(Plane, ClosedExpectationReportsItsBoundary) {
  InvariantOptions o;
  o.expect_closed = true;
  EXPECT_FALSE(check_invariants(make_plane(2, 2, 1.0f, 1.0f), o).ok);
}

TEST(Torus, IsAClosedGenusOneSurface) {
  const TriMesh mesh = make_torus(24, 12, 2.0f, 0.5f);
  EXPECT_EQ(mesh.n_vertices(), 24u * 12u);
  EXPECT_EQ(mesh.n_faces(), 2u * 24u * 12u);
  const InvariantReport r = check_invariants(mesh, closed_with_euler(0));
  EXPECT_TRUE(r.ok) << r.summary();
  EXPECT_EQ(r.euler_characteristic, 0);
}

TEST(Torus, FacesPointAwayFromTheTubeCore) {
  const float major = 2.0f;
  const TriMesh mesh = make_torus(32, 16, major, 0.5f);
  for (const auto f : mesh.faces()) {
    auto it = mesh.cfv_iter(f);
    const Vec3 a = mesh.point(*it), b = mesh.point(*++it), c = mesh.point(*++it);
    const Vec3 centroid = (a + b + c) / 3.0f;
    // nearest point of the core circle
    Vec3 ring(centroid[0], centroid[1], 0.0f);
    ring *= major / ring.norm();
    EXPECT_GT(OpenMesh::dot(area_vector(a, b, c), centroid - ring), 0.0f) << "face " << f.idx();
  }
}

TEST(Torus, SmallestSegmentCountsStillManifold) {
  const InvariantReport r = check_invariants(make_torus(3, 3, 2.0f, 0.5f), closed_with_euler(0));
  EXPECT_TRUE(r.ok) << r.summary();
}

}  // namespace
}  // namespace sculpt::engine
