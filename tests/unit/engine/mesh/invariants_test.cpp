#include "engine/mesh/invariants.h"

#include <gtest/gtest.h>

#include <chrono>
#include <limits>

#include "engine/mesh/primitives.h"
#include "support/mesh_builders.h"

namespace sculpt::engine {
namespace {

using test::make_folded_pair;
using test::make_tetrahedron;
using test::mesh_from_arrays;

bool mentions(const InvariantReport& r, const std::string& needle) {
  for (const std::string& p : r.problems)
    if (p.find(needle) != std::string::npos) return true;
  return false;
}

TEST(Invariants, TetrahedronIsClean) {
  InvariantOptions o;
  o.expect_closed = true;
  o.expected_euler = 2;
  const InvariantReport r = check_invariants(make_tetrahedron(), o);
  EXPECT_TRUE(r.ok) << r.summary();
  EXPECT_EQ(r.n_vertices, 4u);
  EXPECT_EQ(r.n_edges, 6u);
  EXPECT_EQ(r.n_faces, 4u);
  EXPECT_EQ(r.euler_characteristic, 2);
  EXPECT_EQ(r.summary(), "ok: V=4 E=6 F=4 chi=2 boundary=0");
}

TEST(Invariants, FoldedFacePairIsDetected) {
  // the second triangle is turned back over the first: dihedral turn ~170 degrees
  const InvariantReport r = check_invariants(make_folded_pair());
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.folded_edges, 1u);
  EXPECT_TRUE(mentions(r, "folded")) << r.summary();
  // a looser threshold accepts it
  InvariantOptions o;
  o.fold_dot = -1.0;
  EXPECT_TRUE(check_invariants(make_folded_pair(), o).ok);
}

TEST(Invariants, SharpButUnfoldedEdgeIsFine) {
  // a cube edge turns by 90 degrees: far from folded
  EXPECT_TRUE(check_invariants(make_cube()).ok);
}

TEST(Invariants, ZeroAreaFaceIsDegenerate) {
  // vertex 3 sits on edge (0, 1), so face (1, 0, 3) is a sliver of zero area
  TriMesh mesh = mesh_from_arrays({Vec3(0, 0, 0), Vec3(2, 0, 0), Vec3(1, 1, 0), Vec3(1, 0, 0)},
                                  {{0, 1, 2}, {1, 0, 3}});
  const InvariantReport r = check_invariants(mesh);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.degenerate_faces, 1u);
  EXPECT_TRUE(mentions(r, "face 1: degenerate, area 0")) << r.summary();
  // a degenerate face has no normal: it is not also reported as folded
  EXPECT_EQ(r.folded_edges, 0u);
}

TEST(Invariants, SmallAngleThresholdIsOptIn) {
  // a needle: valid area, 1e-3 rad angle
  TriMesh mesh = mesh_from_arrays({Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(1, 0.001f, 0)}, {{0, 1, 2}});
  EXPECT_TRUE(check_invariants(mesh).ok);
  InvariantOptions o;
  o.min_angle_rad = 0.01;
  const InvariantReport r = check_invariants(mesh, o);
  EXPECT_EQ(r.degenerate_faces, 1u);
  EXPECT_TRUE(mentions(r, "min angle")) << r.summary();
}

TEST(Invariants, OpenMeshFailsOnlyWhenClosedIsExpected) {
  const TriMesh plane = make_plane(3, 3, 1.0f, 1.0f);
  const InvariantReport open = check_invariants(plane);
  EXPECT_TRUE(open.ok) << open.summary();
  EXPECT_EQ(open.boundary_edges, 12u);
  InvariantOptions o;
  o.expect_closed = true;
  const InvariantReport closed = check_invariants(plane, o);
  EXPECT_FALSE(closed.ok);
  EXPECT_TRUE(mentions(closed, "12 boundary edges")) << closed.summary();
}

TEST(Invariants, WrongEulerCharacteristicIsReported) {
  InvariantOptions o;
  o.expected_euler = 2;
  const InvariantReport r = check_invariants(make_torus(8, 6, 2.0f, 0.5f), o);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.euler_characteristic, 0);
  EXPECT_TRUE(mentions(r, "euler characteristic 0, expected 2")) << r.summary();
}

TEST(Invariants, DeletedElementsAreIgnored) {
  // delete one face of a tetrahedron (OpenMesh keeps the slots flagged): an open disk, chi 1
  TriMesh mesh = make_tetrahedron();
  mesh.delete_face(FaceHandle(3), false);
  const InvariantReport r = check_invariants(mesh);
  EXPECT_TRUE(r.ok) << r.summary();
  EXPECT_EQ(r.n_faces, 3u);
  EXPECT_EQ(r.n_edges, 6u);
  EXPECT_EQ(r.euler_characteristic, 1);
  EXPECT_EQ(r.boundary_edges, 3u);
}

TEST(Invariants, BowtieVertexIsNonManifold) {
  // two triangles touching at vertex 0 only: its faces form two fans
  TriMesh mesh = mesh_from_arrays(
      {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(1, 1, 0), Vec3(-1, 0, 0), Vec3(-1, -1, 0)},
      {{0, 1, 2}, {0, 3, 4}});
  const InvariantReport r = check_invariants(mesh);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.non_manifold_vertices, 1u);
  EXPECT_TRUE(mentions(r, "vertex 0: non-manifold")) << r.summary();
}

TEST(Invariants, BackToBackDuplicateFacesAreDetected) {
  // a two-triangle "pillow": both faces on vertices {0, 1, 2}, opposite orientation
  TriMesh mesh =
      mesh_from_arrays({Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0)}, {{0, 1, 2}, {0, 2, 1}});
  const InvariantReport r = check_invariants(mesh);
  EXPECT_EQ(r.duplicate_faces, 1u);
  EXPECT_TRUE(mentions(r, "same vertices (0, 1, 2)")) << r.summary();
}

TEST(Invariants, IsolatedVertexIsReported) {
  TriMesh mesh = make_tetrahedron();
  mesh.add_vertex(Vec3(5, 5, 5));
  const InvariantReport r = check_invariants(mesh);
  EXPECT_EQ(r.isolated_vertices, 1u);
  EXPECT_TRUE(mentions(r, "vertex 4: isolated")) << r.summary();
}

TEST(Invariants, NonFinitePositionIsReported) {
  TriMesh mesh = make_tetrahedron();
  mesh.set_point(VertexHandle(2), Vec3(0, std::numeric_limits<float>::quiet_NaN(), 0));
  const InvariantReport r = check_invariants(mesh);
  EXPECT_EQ(r.non_finite_vertices, 1u);
  EXPECT_FALSE(r.ok);
}

TEST(Invariants, CorruptedLinksAreReportedNotFollowed) {
  // break the arrays by hand (set_vertex_handle / set_face_handle touch nothing else): the
  // checker must report, not crash or loop
  {
    TriMesh mesh = make_tetrahedron();
    mesh.set_vertex_handle(mesh.halfedge_handle(FaceHandle(0)), VertexHandle(9999));
    const InvariantReport r = check_invariants(mesh);
    EXPECT_FALSE(r.ok);
    EXPECT_GT(r.deleted_elements_referenced, 0u) << r.summary();
  }
  {
    TriMesh mesh = make_tetrahedron();
    mesh.set_face_handle(mesh.halfedge_handle(FaceHandle(0)), FaceHandle(2));
    const InvariantReport r = check_invariants(mesh);
    EXPECT_FALSE(r.ok);
    EXPECT_GT(r.broken_links, 0u) << r.summary();
  }
}

TEST(Invariants, HalfedgeNamingADeletedFaceIsCounted) {
  TriMesh mesh = make_tetrahedron();
  // flag a face deleted without unlinking it
  mesh.status(FaceHandle(1)).set_deleted(true);
  const InvariantReport r = check_invariants(mesh);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.deleted_faces_referenced, 3u) << r.summary();
}

TEST(Invariants, ProblemListIsCappedButCountsKeepCounting) {
  // 50 separate zero-area triangles
  std::vector<Vec3> points;
  std::vector<std::array<int, 3>> faces;
  for (int i = 0; i < 50; ++i) {
    const float x = 10.0f * i;
    points.insert(points.end(), {Vec3(x, 0, 0), Vec3(x + 1, 0, 0), Vec3(x + 2, 0, 0)});
    faces.push_back({3 * i, 3 * i + 1, 3 * i + 2});
  }
  const InvariantReport r = check_invariants(mesh_from_arrays(points, faces));
  EXPECT_EQ(r.degenerate_faces, 50u);
  EXPECT_EQ(r.problems.size(), InvariantReport::kMaxProblems);
  EXPECT_EQ(r.n_problems, 50u);
  EXPECT_NE(r.summary().find("50 problems"), std::string::npos) << r.summary();
}

TEST(Invariants, SelfIntersectionsAreOptIn) {
  // two separate triangles, one piercing the other: topologically a clean open mesh
  const TriMesh mesh =
      mesh_from_arrays({Vec3(0, 0, 0), Vec3(2, 0, 0), Vec3(0, 2, 0), Vec3(0.5f, 0.5f, -1),
                        Vec3(0.5f, 0.5f, 1), Vec3(-1, -1, 0)},
                       {{0, 1, 2}, {3, 4, 5}});
  const InvariantReport by_default = check_invariants(mesh);
  EXPECT_TRUE(by_default.ok) << by_default.summary();
  EXPECT_EQ(by_default.intersecting_pairs, 0u);
  InvariantOptions o;
  o.check_self_intersections = true;
  const InvariantReport r = check_invariants(mesh, o);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.intersecting_pairs, 1u);
  EXPECT_EQ(r.n_problems, 1u);
  EXPECT_TRUE(mentions(r, "faces 0 and 1: intersect")) << r.summary();
  // a clean closed shape passes with the check on
  const InvariantReport sphere = check_invariants(make_icosphere(3), o);
  EXPECT_TRUE(sphere.ok) << sphere.summary();
}

TEST(Invariants, IntersectingPairsKeepCountingPastTheList) {
  // four icosphere vertices pushed through to beyond the far side: each fan pierces the
  // faces around the antipode (about 10 pairs each), more than the problem list holds
  TriMesh mesh = make_icosphere(3);
  for (int i = 0; i < 4; ++i) mesh.set_point(VertexHandle(i), mesh.point(VertexHandle(i)) * -1.5f);
  InvariantOptions o;
  o.check_self_intersections = true;
  o.fold_dot = -1.0;  // count only the intersections
  const InvariantReport r = check_invariants(mesh, o);
  EXPECT_GT(r.intersecting_pairs, InvariantReport::kMaxProblems);
  EXPECT_EQ(r.n_problems, r.intersecting_pairs) << r.summary();
  EXPECT_EQ(r.problems.size(), InvariantReport::kMaxProblems);
}

TEST(Invariants, BendsAreCountedButAreNoProblem) {
  // a cube: 12 edges at 90 degrees (not over 90) and 6 flat diagonals
  const InvariantReport cube = check_invariants(make_cube());
  EXPECT_TRUE(cube.ok) << cube.summary();
  EXPECT_EQ(cube.bends_over_30, 12u);
  EXPECT_EQ(cube.bends_over_60, 12u);
  EXPECT_EQ(cube.bends_over_90, 0u);
  EXPECT_NEAR(cube.max_bend_deg, 90.0, 1e-4);
  // the folded pair bends by ~172 degrees: a problem as a fold, counted as a bend too
  const InvariantReport folded = check_invariants(make_folded_pair());
  EXPECT_EQ(folded.folded_edges, 1u);
  EXPECT_EQ(folded.bends_over_90, 1u);
  EXPECT_GT(folded.max_bend_deg, 150.0);
  // an open flat grid: no bends at all
  const InvariantReport plane = check_invariants(make_plane(3, 3, 1.0f, 1.0f));
  EXPECT_EQ(plane.bends_over_30, 0u);
  EXPECT_EQ(plane.max_bend_deg, 0.0);
}

TEST(Invariants, LargeMeshIsCheckedQuickly) {
  // level 7: 327'680 faces. The performance figure belongs in bench/, so only a generous
  // bound guards against an accidental quadratic pass (sanitizer builds included).
  const TriMesh mesh = make_icosphere(7);
  const auto start = std::chrono::steady_clock::now();
  InvariantOptions o;
  o.expect_closed = true;
  o.expected_euler = 2;
  const InvariantReport r = check_invariants(mesh, o);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_TRUE(r.ok) << r.summary();
  EXPECT_LT(seconds, 10.0);
}

}  // namespace
}  // namespace sculpt::engine
