#include "engine/mesh/surface_quality.h"

#include <gtest/gtest.h>

#include <array>
#include <chrono>
#include <cmath>
#include <random>
#include <vector>

#include "engine/mesh/invariants.h"
#include "engine/mesh/primitives.h"
#include "support/mesh_builders.h"

namespace sculpt::engine {
namespace {

using test::make_tetrahedron;
using test::mesh_from_arrays;

constexpr double kPi = 3.14159265358979323846;

SurfaceOptions with_intersections() {
  SurfaceOptions o;
  o.check_intersections = true;
  return o;
}

// The reference: every pair of faces through faces_intersect, O(F^2). `in_set` (by face
// index) restricts it to pairs with at least one face in the set.
std::size_t brute_force_pairs(const TriMesh& mesh, const std::vector<char>* in_set = nullptr) {
  std::size_t n = 0;
  const int nf = static_cast<int>(mesh.n_faces());
  for (int i = 0; i < nf; ++i)
    for (int j = i + 1; j < nf; ++j) {
      if (in_set != nullptr && !(*in_set)[static_cast<std::size_t>(i)] &&
          !(*in_set)[static_cast<std::size_t>(j)])
        continue;
      if (faces_intersect(mesh, FaceHandle(i), FaceHandle(j))) ++n;
    }
  return n;
}

std::size_t count_pairs(const TriMesh& mesh) { return count_intersecting_pairs(mesh, nullptr); }

// Two triangles with no shared vertex, as a two-face mesh.
TriMesh pair_mesh(const std::array<Vec3, 3>& a, const std::array<Vec3, 3>& b) {
  return mesh_from_arrays({a[0], a[1], a[2], b[0], b[1], b[2]}, {{0, 1, 2}, {3, 4, 5}});
}

// Triangle A = (0,0,0), (1,0,0), (0,1,0) in z = 0, and triangle B = (0,0,0), p, q: the two
// share vertex 0 and nothing else (a bowtie: non-manifold, but OpenMesh accepts it).
TriMesh shared_vertex_mesh(const Vec3& p, const Vec3& q) {
  return mesh_from_arrays({Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), p, q},
                          {{0, 1, 2}, {0, 3, 4}});
}

// A fixed rotation (axis (1, 2, 3), 0.7 rad) in double, rounded to float: takes points off
// the axis planes so that "coplanar" is only true up to float rounding.
Vec3 tilt(const Vec3& p) {
  const double n = std::sqrt(14.0);
  const double k[3] = {1.0 / n, 2.0 / n, 3.0 / n};
  const double c = std::cos(0.7), s = std::sin(0.7);
  const double v[3] = {p[0], p[1], p[2]};
  const double kv = k[0] * v[0] + k[1] * v[1] + k[2] * v[2];
  const double kxv[3] = {k[1] * v[2] - k[2] * v[1], k[2] * v[0] - k[0] * v[2],
                         k[0] * v[1] - k[1] * v[0]};
  Vec3 out;
  for (int i = 0; i < 3; ++i)
    out[i] = static_cast<float>(v[i] * c + kxv[i] * s + k[i] * kv * (1.0 - c));
  return out;
}

// --- bends ---------------------------------------------------------------------------------

TEST(SurfaceBends, FlatGridHasNoBends) {
  // every pair of neighbours is exactly coplanar (z = 0): the normals must agree to the bit,
  // and the 1-ring fans, all coplanar, must not read as overlapping
  const TriMesh plane = make_plane(8, 8, 2.0f, 2.0f);
  const SurfaceReport r = measure_surface(plane, nullptr, with_intersections());
  // E = V + F - chi = 81 + 128 - 1 = 208, of which 2 * (8 + 8) = 32 are on the boundary
  EXPECT_EQ(r.interior_edges, 176u);
  EXPECT_EQ(r.bends_over_30, 0u);
  EXPECT_EQ(r.bends_over_60, 0u);
  EXPECT_EQ(r.bends_over_90, 0u);
  EXPECT_EQ(r.max_bend_deg, 0.0);
  EXPECT_EQ(r.degenerate_faces, 0u);
  EXPECT_TRUE(r.intersections_checked);
  EXPECT_EQ(r.intersecting_pairs, 0u);
}

// Hinge k: triangles (0,0,0) (1,0,0) (0.5,1,0) and (1,0,0) (0,0,0) q, q rotated about the
// x axis from (0.5,-1,0) by `degrees`: the bend across the shared edge is exactly `degrees`.
// Hinges sit 3 apart along x and share no vertex.
TriMesh hinges(const std::vector<double>& degrees) {
  std::vector<Vec3> points;
  std::vector<std::array<int, 3>> faces;
  for (std::size_t k = 0; k < degrees.size(); ++k) {
    const float x = 3.0f * static_cast<float>(k);
    const double b = degrees[k] * kPi / 180.0;
    const int o = static_cast<int>(points.size());
    points.insert(points.end(), {Vec3(x, 0, 0), Vec3(x + 1, 0, 0), Vec3(x + 0.5f, 1, 0),
                                 Vec3(x + 0.5f, static_cast<float>(-std::cos(b)),
                                      static_cast<float>(std::sin(b)))});
    faces.push_back({o, o + 1, o + 2});
    faces.push_back({o + 1, o, o + 3});
  }
  return mesh_from_arrays(points, faces);
}

TEST(SurfaceBends, HingeAnglesAreCountedExactly) {
  // each hinge is one interior edge at a known angle; 20 / 45 / 75 / 120 lie between the
  // thresholds, so a threshold off by a few degrees or a dot taken the wrong way round
  // (bend vs. dihedral: 180 - x) changes the counts
  for (const double deg : {20.0, 45.0, 75.0, 120.0}) {
    const SurfaceReport r = measure_surface(hinges({deg}), nullptr);
    EXPECT_EQ(r.interior_edges, 1u);
    EXPECT_NEAR(r.max_bend_deg, deg, 1e-4) << deg;
  }
  const TriMesh mesh = hinges({20.0, 45.0, 75.0, 120.0});
  const SurfaceReport r = measure_surface(mesh, nullptr, with_intersections());
  EXPECT_EQ(r.interior_edges, 4u);
  EXPECT_EQ(r.bends_over_30, 3u);  // 45, 75, 120
  EXPECT_EQ(r.bends_over_60, 2u);  // 75, 120
  EXPECT_EQ(r.bends_over_90, 1u);  // 120
  EXPECT_NEAR(r.max_bend_deg, 120.0, 1e-4);
  EXPECT_EQ(r.intersecting_pairs, 0u);  // hinge faces share an edge: never counted
  EXPECT_FALSE(measure_surface(mesh, nullptr).intersections_checked);
}

TEST(SurfaceBends, AnEdgeCountsWhenOneOfItsFacesIsInTheSet) {
  const TriMesh mesh = hinges({20.0, 45.0, 75.0, 120.0});
  // face 5 is the second face of the 75-degree hinge; its partner is not in the set
  const std::vector<FaceHandle> one = {FaceHandle(5)};
  const SurfaceReport r = measure_surface(mesh, &one);
  EXPECT_EQ(r.interior_edges, 1u);
  EXPECT_EQ(r.bends_over_60, 1u);
  EXPECT_EQ(r.bends_over_90, 0u);
  EXPECT_NEAR(r.max_bend_deg, 75.0, 1e-4);
  // both faces of a hinge in the set, given twice and out of order: still one edge
  const std::vector<FaceHandle> both = {FaceHandle(7), FaceHandle(6), FaceHandle(7)};
  EXPECT_EQ(measure_surface(mesh, &both).interior_edges, 1u);
  // an interior face of a grid has three interior edges; invalid handles are ignored
  const TriMesh plane = make_plane(4, 4, 1.0f, 1.0f);
  const std::vector<FaceHandle> inner = {FaceHandle(10), FaceHandle(-1), FaceHandle(9999)};
  EXPECT_EQ(measure_surface(plane, &inner).interior_edges, 3u);
  const std::vector<FaceHandle> none;
  EXPECT_EQ(measure_surface(plane, &none).interior_edges, 0u);
}

TEST(SurfaceBends, IcosphereBendsAreTheKnownDihedrals) {
  // level 0 is the icosahedron: every edge bends by 180 - 138.19 = 41.81 degrees (cos =
  // sqrt(5) / 3). Level 1 (midpoints projected onto the sphere) has two classes of 60 edges
  // at 18.029 and 22.459 degrees, level 3 tops out at 5.752 (computed independently, in
  // double, from the same construction)
  const SurfaceReport l0 = measure_surface(make_icosphere(0), nullptr, with_intersections());
  EXPECT_EQ(l0.interior_edges, 30u);
  EXPECT_EQ(l0.bends_over_30, 30u);
  EXPECT_EQ(l0.bends_over_60, 0u);
  EXPECT_NEAR(l0.max_bend_deg, std::acos(std::sqrt(5.0) / 3.0) * 180.0 / kPi, 1e-4);
  EXPECT_EQ(l0.intersecting_pairs, 0u);

  const SurfaceReport l1 = measure_surface(make_icosphere(1), nullptr, with_intersections());
  EXPECT_EQ(l1.interior_edges, 120u);
  EXPECT_EQ(l1.bends_over_30, 0u);
  EXPECT_NEAR(l1.max_bend_deg, 22.4589, 1e-3);
  EXPECT_EQ(l1.intersecting_pairs, 0u);

  const SurfaceReport l3 = measure_surface(make_icosphere(3), nullptr, with_intersections());
  EXPECT_EQ(l3.interior_edges, 1920u);
  EXPECT_EQ(l3.bends_over_30, 0u);
  EXPECT_NEAR(l3.max_bend_deg, 5.7516, 1e-3);
  EXPECT_EQ(l3.intersecting_pairs, 0u);
}

TEST(SurfaceBends, DegenerateFacesAreCountedAndTheirEdgesSkipped) {
  // vertex 3 sits on edge (0, 1): face 1 has zero area and no normal to bend against
  const TriMesh mesh = mesh_from_arrays(
      {Vec3(0, 0, 0), Vec3(2, 0, 0), Vec3(1, 1, 0), Vec3(1, 0, 0)}, {{0, 1, 2}, {1, 0, 3}});
  const SurfaceReport r = measure_surface(mesh, nullptr, with_intersections());
  EXPECT_EQ(r.degenerate_faces, 1u);
  EXPECT_EQ(r.interior_edges, 0u);
  EXPECT_EQ(r.max_bend_deg, 0.0);
  EXPECT_EQ(r.intersecting_pairs, 0u);
  const std::vector<FaceHandle> good = {FaceHandle(0)};
  EXPECT_EQ(measure_surface(mesh, &good).degenerate_faces, 0u);
}

// --- intersections -------------------------------------------------------------------------

TEST(SurfaceIntersections, TwoCrossingTrianglesAreOnePair) {
  // B's vertical edge pierces A's interior; no vertex of either lies in the other, so only
  // an edge test finds it
  const std::array<Vec3, 3> a = {Vec3(0, 0, 0), Vec3(2, 0, 0), Vec3(0, 2, 0)};
  const TriMesh crossing =
      pair_mesh(a, {Vec3(0.5f, 0.5f, -1), Vec3(0.5f, 0.5f, 1), Vec3(-1, -1, 0)});
  EXPECT_EQ(count_pairs(crossing), 1u);
  EXPECT_EQ(measure_surface(crossing, nullptr, with_intersections()).intersecting_pairs, 1u);
  // restricted: a set holding either face sees the pair, an empty set sees nothing
  const std::vector<FaceHandle> first = {FaceHandle(0)}, second = {FaceHandle(1)}, none;
  EXPECT_EQ(count_intersecting_pairs(crossing, &first), 1u);
  EXPECT_EQ(count_intersecting_pairs(crossing, &second), 1u);
  EXPECT_EQ(count_intersecting_pairs(crossing, &none), 0u);
  std::vector<std::pair<FaceHandle, FaceHandle>> listed;
  EXPECT_EQ(count_intersecting_pairs(crossing, nullptr, 1e-12, &listed, 5), 1u);
  ASSERT_EQ(listed.size(), 1u);
  EXPECT_EQ(listed[0].first, FaceHandle(0));
  EXPECT_EQ(listed[0].second, FaceHandle(1));

  // linked like two chain links: A's edge (0,0,0)-(2,0,0) passes through B at (1,0,0) and
  // B's edge (1,1,-1)-(1,1,1) through A at (1,1,0); no corner of either is in the other
  EXPECT_EQ(count_pairs(pair_mesh({Vec3(0, 0, 0), Vec3(2, 0, 0), Vec3(1, 2, 0)},
                                  {Vec3(1, 1, -1), Vec3(1, 1, 1), Vec3(1, -1, 0)})),
            1u);

  // the planes cross, and the crossing line passes through both triangles, but through
  // different stretches of it: a test of the planes alone (or of either triangle against
  // the other's plane) would say yes
  EXPECT_EQ(
      count_pairs(pair_mesh(a, {Vec3(2.5f, 2.5f, -1), Vec3(2.5f, 2.5f, 1), Vec3(1.5f, 1, 0)})), 0u);
  // the same with B's third corner moved onto A's hypotenuse: touching counts
  EXPECT_EQ(count_pairs(pair_mesh(a, {Vec3(2.5f, 2.5f, -1), Vec3(2.5f, 2.5f, 1), Vec3(1, 1, 0)})),
            1u);
  // far apart
  EXPECT_EQ(count_pairs(pair_mesh(a, {Vec3(5, 5, -1), Vec3(5, 5, 1), Vec3(6, 5, 0)})), 0u);
}

TEST(SurfaceIntersections, ClosedShapesHaveNone) {
  // every pair of a tetrahedron's faces shares an edge: touching along it by construction,
  // which must not count
  const TriMesh tet = make_tetrahedron();
  EXPECT_EQ(count_pairs(tet), 0u);
  EXPECT_EQ(brute_force_pairs(tet), 0u);
  // the cube: coplanar pairs (a side's two triangles share the diagonal) and perpendicular
  // pairs sharing one corner only
  EXPECT_EQ(count_pairs(make_cube()), 0u);
  EXPECT_EQ(brute_force_pairs(make_cube()), 0u);
  EXPECT_EQ(count_pairs(make_torus(12, 8, 2.0f, 0.5f)), 0u);
}

TEST(SurfaceIntersections, SharingOneVertexCountsOnlyOverlapBeyondIt) {
  // B's far edge passes through A's interior at (0.3, 0.3, 0)
  EXPECT_EQ(count_pairs(shared_vertex_mesh(Vec3(0.5f, 0.1f, 0.5f), Vec3(0.1f, 0.5f, -0.5f))), 1u);
  // B above A, meeting it only at the shared vertex
  EXPECT_EQ(count_pairs(shared_vertex_mesh(Vec3(0.5f, 0.1f, 0.5f), Vec3(0.1f, 0.5f, 0.5f))), 0u);
  // hard: B crosses A's plane, and the crossing line runs through the shared vertex, but B
  // leaves it away from A (towards -x -y); a general triangle test reports the touch at v
  EXPECT_EQ(count_pairs(shared_vertex_mesh(Vec3(-0.5f, -0.1f, 0.5f), Vec3(-0.1f, -0.5f, -0.5f))),
            0u);
  // coplanar, sectors overlapping
  EXPECT_EQ(count_pairs(shared_vertex_mesh(Vec3(2, 1, 0), Vec3(1, 2, 0))), 1u);
  // coplanar, B small and inside A's corner: no edge of B crosses an edge of A
  EXPECT_EQ(count_pairs(shared_vertex_mesh(Vec3(0.2f, 0.1f, 0), Vec3(0.1f, 0.2f, 0))), 1u);
  // coplanar, opposite sectors: only the vertex is shared, the coplanar path must see that
  EXPECT_EQ(count_pairs(shared_vertex_mesh(Vec3(-1, 0, 0), Vec3(0, -1, 0))), 0u);
  // coplanar, B's edge runs along A's edge from the shared vertex: a segment in common
  // beyond it (conservative: counts)
  EXPECT_EQ(count_pairs(shared_vertex_mesh(Vec3(0.5f, 0, 0), Vec3(0, -1, 0))), 1u);

  // the geometric function, with the shared corner at other positions of the arrays
  const Vec3 a[3] = {Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0, 0, 0)};  // shared corner: 2
  const Vec3 yes[3] = {Vec3(0.1f, 0.5f, -0.5f), Vec3(0, 0, 0), Vec3(0.5f, 0.1f, 0.5f)};  // 1
  const Vec3 no[3] = {Vec3(-0.1f, -0.5f, -0.5f), Vec3(0, 0, 0), Vec3(-0.5f, -0.1f, 0.5f)};
  EXPECT_TRUE(triangles_overlap_beyond_shared_vertex(a, 2, yes, 1));
  EXPECT_TRUE(triangles_overlap_beyond_shared_vertex(yes, 1, a, 2));
  EXPECT_FALSE(triangles_overlap_beyond_shared_vertex(a, 2, no, 1));
  EXPECT_FALSE(triangles_overlap_beyond_shared_vertex(no, 1, a, 2));
  // and the general test does report the touch at the shared point
  EXPECT_TRUE(triangles_intersect(a, no));
}

TEST(SurfaceIntersections, CoplanarOverlapsCount) {
  const std::array<Vec3, 3> a = {Vec3(0, 0, 0), Vec3(2, 0, 0), Vec3(0, 2, 0)};
  // partial overlap: edges cross
  const std::array<Vec3, 3> partial = {Vec3(0.5f, 0.5f, 0), Vec3(3, 0.5f, 0), Vec3(0.5f, 3, 0)};
  EXPECT_EQ(count_pairs(pair_mesh(a, partial)), 1u);
  // containment: no edges cross, only "a corner inside" finds it
  const std::array<Vec3, 3> inside = {Vec3(0.2f, 0.2f, 0), Vec3(0.6f, 0.2f, 0),
                                      Vec3(0.2f, 0.6f, 0)};
  EXPECT_EQ(count_pairs(pair_mesh(a, inside)), 1u);
  EXPECT_EQ(count_pairs(pair_mesh(inside, a)), 1u);
  // coplanar, apart (the bounding boxes overlap, the triangles do not)
  const std::array<Vec3, 3> apart = {Vec3(1.5f, 1.5f, 0), Vec3(3, 1.5f, 0), Vec3(1.5f, 3, 0)};
  EXPECT_EQ(count_pairs(pair_mesh(a, apart)), 0u);
  // the same in a tilted plane, where float rounding leaves the corners ~1e-7 off a common
  // plane: the near-coplanar overlaps still count, the separated pair still does not
  const auto tilted = [](const std::array<Vec3, 3>& t) {
    return std::array<Vec3, 3>{tilt(t[0]), tilt(t[1]), tilt(t[2])};
  };
  EXPECT_EQ(count_pairs(pair_mesh(tilted(a), tilted(partial))), 1u);
  EXPECT_EQ(count_pairs(pair_mesh(tilted(a), tilted(inside))), 1u);
  EXPECT_EQ(count_pairs(pair_mesh(tilted(a), tilted(apart))), 0u);
  // stacked 1e-3 apart: parallel, overlapping in projection, but not touching (the
  // coplanarity tolerance, ~4e-6 here, is far below this); tilted so that the boxes overlap
  // and the triangle test, not the box test, decides
  const std::array<Vec3, 3> above = {Vec3(0.2f, 0.2f, 1e-3f), Vec3(0.6f, 0.2f, 1e-3f),
                                     Vec3(0.2f, 0.6f, 1e-3f)};
  EXPECT_EQ(count_pairs(pair_mesh(a, above)), 0u);
  EXPECT_EQ(count_pairs(pair_mesh(tilted(a), tilted(above))), 0u);
  // small triangles far from the origin: float rounding (~6e-6 at 100) takes the tilted
  // corners further off a common plane than the triangles' size would suggest; the overlap
  // still counts
  const auto far = [&](const std::array<Vec3, 3>& t) {
    std::array<Vec3, 3> out;
    for (int i = 0; i < 3; ++i) out[i] = tilt(t[i] * 0.01f + Vec3(100, 100, 100));
    return out;
  };
  EXPECT_EQ(count_pairs(pair_mesh(far(a), far(partial))), 1u);
  EXPECT_EQ(count_pairs(pair_mesh(far(a), far(inside))), 1u);
  EXPECT_EQ(count_pairs(pair_mesh(far(a), far(apart))), 0u);
}

TEST(SurfaceIntersections, AnEdgeEndingNearAPlaneIsJudgedWhereItEnds) {
  // hard: triangle A's corner a0 lies 3e-7 above B's plane (z = 0), inside the tolerance,
  // but 1.4e-4 outside B in the plane; its edges rise from there at a slope of ~1e-3, so
  // their lines reach z = 0 some 2.4e-4 further on, inside B. The triangles do not meet
  // (A's lowest point is a0; checked with exact rationals): extending a nearly parallel edge
  // to the plane would report a touch that is not there (found on a sculpted mesh)
  const TriMesh mesh =
      pair_mesh({Vec3(1.0f, 0.0f, 0.0f), Vec3(1.01f, 0.0f, 0.0f), Vec3(1.0f, 0.01f, 0.0f)},
                {Vec3(1.0051f, 0.0051f, 3e-7f), Vec3(1.0151f, 0.0051f, 1.3e-5f),
                 Vec3(1.0151f, 0.0151f, 1.3e-5f)});
  EXPECT_EQ(count_pairs(mesh), 0u);
  // lowered onto the plane at a point inside B, it touches
  const TriMesh touching =
      pair_mesh({Vec3(1.0f, 0.0f, 0.0f), Vec3(1.01f, 0.0f, 0.0f), Vec3(1.0f, 0.01f, 0.0f)},
                {Vec3(1.0041f, 0.0041f, 3e-7f), Vec3(1.0141f, 0.0041f, 1.3e-5f),
                 Vec3(1.0141f, 0.0141f, 1.3e-5f)});
  EXPECT_EQ(count_pairs(touching), 1u);
}

TEST(SurfaceIntersections, VertexPushedThroughTheSphereIsFound) {
  TriMesh sphere = make_icosphere(2);
  ASSERT_EQ(count_pairs(sphere), 0u);
  // vertex 0 moved through the centre to beyond the far side: its fan now pierces the faces
  // around the antipode
  const Vec3 p = sphere.point(VertexHandle(0));
  sphere.set_point(VertexHandle(0), p * -1.5f);
  const std::size_t n = count_pairs(sphere);
  EXPECT_GT(n, 0u);
  EXPECT_EQ(n, brute_force_pairs(sphere));
  EXPECT_EQ(measure_surface(sphere, nullptr, with_intersections()).intersecting_pairs, n);
  // the region of the faces around the moved vertex sees all of them (every pair involves
  // one of its fan faces)
  std::vector<FaceHandle> fan;
  for (const FaceHandle f : faces_around(sphere, VertexHandle(0))) fan.push_back(f);
  EXPECT_EQ(count_intersecting_pairs(sphere, &fan), n);
}

TEST(SurfaceIntersections, AcceleratedCountEqualsBruteForce) {
  // a level-2 icosphere (320 faces, 51,040 pairs) with every coordinate moved at random by
  // up to 0.3 (edges are ~0.3): crumpled, with many crossings, shared-vertex overlaps and
  // near misses; the tree must find exactly the pairs the all-pairs loop finds
  TriMesh mesh = make_icosphere(2);
  std::mt19937 rng(12345);  // note: mt19937's sequence is fixed by the standard, unlike
                            // the distributions'
  const auto jitter = [&] { return static_cast<float>((rng() / 4294967295.0 * 2.0 - 1.0) * 0.3); };
  for (const VertexHandle v : mesh.vertices())
    mesh.set_point(v, mesh.point(v) + Vec3(jitter(), jitter(), jitter()));
  const std::size_t fast = count_pairs(mesh);
  EXPECT_GT(fast, 10u) << "too few pairs: the comparison would prove little";
  EXPECT_EQ(fast, brute_force_pairs(mesh));

  // restricted to a set: the faces with an even index, and a small patch
  std::vector<FaceHandle> even;
  std::vector<char> even_mask(mesh.n_faces(), 0);
  for (int i = 0; i < static_cast<int>(mesh.n_faces()); i += 2) {
    even.push_back(FaceHandle(i));
    even_mask[static_cast<std::size_t>(i)] = 1;
  }
  EXPECT_EQ(count_intersecting_pairs(mesh, &even), brute_force_pairs(mesh, &even_mask));
  std::vector<FaceHandle> patch;
  std::vector<char> patch_mask(mesh.n_faces(), 0);
  for (int i = 40; i < 60; ++i) {
    patch.push_back(FaceHandle(i));
    patch_mask[static_cast<std::size_t>(i)] = 1;
  }
  const std::size_t in_patch = count_intersecting_pairs(mesh, &patch);
  EXPECT_EQ(in_patch, brute_force_pairs(mesh, &patch_mask));
  EXPECT_LT(in_patch, fast);

  // every listed pair is one the reference agrees with
  std::vector<std::pair<FaceHandle, FaceHandle>> listed;
  count_intersecting_pairs(mesh, nullptr, 1e-12, &listed, 8);
  EXPECT_EQ(listed.size(), 8u);
  for (const auto& [f, g] : listed) {
    EXPECT_LT(f.idx(), g.idx());
    EXPECT_TRUE(faces_intersect(mesh, f, g));
  }
}

TEST(SurfaceIntersections, DeletedAndDegenerateFacesAreSkipped) {
  // a crossing pair; then the piercing face is deleted (OpenMesh keeps the slot flagged)
  TriMesh mesh = pair_mesh({Vec3(0, 0, 0), Vec3(2, 0, 0), Vec3(0, 2, 0)},
                           {Vec3(0.5f, 0.5f, -1), Vec3(0.5f, 0.5f, 1), Vec3(-1, -1, 0)});
  mesh.delete_face(FaceHandle(1), false);
  EXPECT_EQ(count_pairs(mesh), 0u);
  EXPECT_FALSE(faces_intersect(mesh, FaceHandle(0), FaceHandle(1)));
  // a zero-area sliver lying across a triangle is not a surface to intersect
  const TriMesh sliver =
      pair_mesh({Vec3(0, 0, 0), Vec3(2, 0, 0), Vec3(0, 2, 0)},
                {Vec3(0.5f, 0.5f, -1), Vec3(0.5f, 0.5f, 1), Vec3(0.5f, 0.5f, 0)});
  EXPECT_EQ(count_pairs(sliver), 0u);
}

TEST(SurfaceIntersections, LargeMeshIsCheckedQuickly) {
  // level 7: 327,680 faces. A generous bound against an accidental quadratic pass
  // (sanitizer builds included); the figure for level 8 is in the module's header
  const TriMesh mesh = make_icosphere(7);
  const auto start = std::chrono::steady_clock::now();
  const SurfaceReport r = measure_surface(mesh, nullptr, with_intersections());
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(r.intersecting_pairs, 0u);
  EXPECT_EQ(r.interior_edges, 491520u);
  EXPECT_LT(seconds, 20.0);
}

}  // namespace
}  // namespace sculpt::engine
