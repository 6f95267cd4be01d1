// Edge flips (ops/flip.h): an edge is flipped where that brings valences toward 6 and
// keeps the shape, and nowhere else: not on a regular mesh, not across the domain's border,
// not into faces above the detail size. Flips never move a vertex.

#include "engine/ops/flip.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <iostream>
#include <random>
#include <set>
#include <vector>

#include "engine/mesh/geometry.h"
#include "engine/mesh/primitives.h"
#include "support/sculpt_support.h"

namespace sculpt::engine {
namespace {

using test::mesh_is_valid;

constexpr int kCells = 6;

// A flat (kCells x kCells) grid of unit cells, each split along its (i, j)-(i+1, j+1)
// diagonal except cell (odd_i, odd_j) when given, split along the other one. The regular
// grid has valence 6 at every interior vertex; the odd cell takes an edge from the two
// corners of the usual diagonal (valence 5) and gives one to the other two (7): one flip
// puts that right, with right isosceles triangles (45 degrees) before and after.
TriMesh make_grid(int odd_i = -1, int odd_j = -1) {
  TriMesh mesh;
  std::vector<VertexHandle> vs;
  for (int j = 0; j <= kCells; ++j)
    for (int i = 0; i <= kCells; ++i)
      vs.push_back(mesh.add_vertex(Vec3(static_cast<float>(i), static_cast<float>(j), 0.0f)));
  auto at = [&](int i, int j) { return vs[static_cast<std::size_t>(j * (kCells + 1) + i)]; };
  for (int j = 0; j < kCells; ++j)
    for (int i = 0; i < kCells; ++i) {
      if (i == odd_i && j == odd_j) {
        mesh.add_face(at(i, j), at(i + 1, j), at(i, j + 1));
        mesh.add_face(at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
      } else {
        mesh.add_face(at(i, j), at(i + 1, j), at(i + 1, j + 1));
        mesh.add_face(at(i, j), at(i + 1, j + 1), at(i, j + 1));
      }
    }
  return mesh;
}

FaceSet all_faces(AdaptiveMesh& am) {
  FaceSet s;
  s.reset(am);
  for (auto f : am.mesh().faces()) s.insert(am, f);
  return s;
}

// Every live face as its sorted vertex indices: the connectivity, whatever the handles.
std::set<std::array<int, 3>> triangles(const TriMesh& m) {
  std::set<std::array<int, 3>> out;
  for (auto f : m.faces()) {
    std::array<int, 3> t{};
    int k = 0;
    for (auto v : m.fv_range(f)) t[static_cast<std::size_t>(k++)] = v.idx();
    std::sort(t.begin(), t.end());
    out.insert(t);
  }
  return out;
}

// Sum over vertices of (valence - target)^2, target 6 inside and 4 on the boundary: what
// the flips lower.
int valence_deviation(const TriMesh& m) {
  int sum = 0;
  for (auto v : m.vertices()) {
    const int d = static_cast<int>(m.valence(v)) - (m.is_boundary(v) ? 4 : 6);
    sum += d * d;
  }
  return sum;
}

std::vector<Vec3> positions(const TriMesh& m) {
  std::vector<Vec3> out;
  for (auto v : m.vertices()) out.push_back(m.point(v));
  return out;
}

TEST(Flip, TheOddDiagonalIsFlippedBackToTheRegularGrid) {
  AdaptiveMesh am(make_grid(2, 3));
  const std::vector<Vec3> before = positions(am.mesh());
  FaceSet d = all_faces(am);
  const FlipStats s = flip_edges(am, d, 2.0f, FlipOptions{});
  EXPECT_EQ(s.edges_flipped, 1u);
  EXPECT_EQ(triangles(am.mesh()), triangles(make_grid()));
  EXPECT_EQ(positions(am.mesh()), before);
  EXPECT_TRUE(mesh_is_valid(am, 1, false));
}

TEST(Flip, ARegularGridIsLeftAlone) {
  // every flip there moves valences away from 6 and makes no better-shaped pair
  AdaptiveMesh am(make_grid());
  const std::uint64_t fingerprint = am.fingerprint();
  FaceSet d = all_faces(am);
  FlipOptions o;
  o.rounds = 3;
  EXPECT_EQ(flip_edges(am, d, 2.0f, o).edges_flipped, 0u);
  EXPECT_EQ(am.fingerprint(), fingerprint);
}

TEST(Flip, AnEdgeWithAFaceOutsideTheDomainIsNotFlipped) {
  AdaptiveMesh am(make_grid(2, 3));
  const auto odd = triangles(am.mesh());
  // the domain: every face but one of the odd cell's two, (3, 3) (3, 4) (2, 4)
  auto idx = [](int i, int j) { return j * (kCells + 1) + i; };
  std::array<int, 3> outside{idx(3, 3), idx(2, 4), idx(3, 4)};
  std::sort(outside.begin(), outside.end());
  ASSERT_EQ(odd.count(outside), 1u);
  FaceSet d;
  d.reset(am);
  for (auto f : am.mesh().faces()) {
    std::array<int, 3> t{};
    int k = 0;
    for (auto v : am.mesh().fv_range(f)) t[static_cast<std::size_t>(k++)] = v.idx();
    std::sort(t.begin(), t.end());
    if (t != outside) d.insert(am, f);
  }
  ASSERT_EQ(d.faces.size(), am.mesh().n_faces() - 1);
  EXPECT_EQ(flip_edges(am, d, 2.0f, FlipOptions{}).edges_flipped, 0u);
  EXPECT_EQ(triangles(am.mesh()), odd);
}

TEST(Flip, NoFlipMakesAFaceAboveTheDetailSize) {
  // the new pair's incircle radius (0.29) is above the threshold of detail 0.5 (0.14); so
  // is the old pair's, and a flip of faces already above it may not grow them: none passes
  // 0.29 after the flips
  AdaptiveMesh am(make_grid(2, 3));
  float before = 0.0f;
  for (auto f : am.mesh().faces()) {
    const FacePoints p = face_points(am.mesh(), f);
    before = std::max(before, incircle_radius(p.p[0], p.p[1], p.p[2]));
  }
  FaceSet d = all_faces(am);
  flip_edges(am, d, 0.5f, FlipOptions{});
  for (auto f : am.mesh().faces()) {
    const FacePoints p = face_points(am.mesh(), f);
    EXPECT_LE(incircle_radius(p.p[0], p.p[1], p.p[2]), before * 1.0001f);
  }
  // within the detail (0.29 <= threshold of detail 1.5), no flip may pass it either
  AdaptiveMesh fine(make_grid(2, 3));
  FaceSet all = all_faces(fine);
  flip_edges(fine, all, 1.5f, FlipOptions{});
  for (auto f : fine.mesh().faces()) {
    const FacePoints p = face_points(fine.mesh(), f);
    EXPECT_LE(incircle_radius(p.p[0], p.p[1], p.p[2]), incircle_threshold(1.5f));
  }
}

TEST(Flip, ScrambledSphereGetsCloserToValenceSixAndStaysValid) {
  // seeded random flips scramble an icosphere's valences; flip_edges must lower the
  // deviation, keep the mesh closed and valid (chi = 2), move no vertex, and make no face
  // above the detail size
  std::uint64_t seed = std::random_device{}();
  std::cout << "[ flip     ] seed " << seed << "\n";
  SCOPED_TRACE("seed " + std::to_string(seed));
  std::mt19937_64 rng(seed);
  AdaptiveMesh am(make_icosphere(3));
  const std::size_t n_edges = am.mesh().n_edges();
  for (int k = 0, flipped = 0; k < 2000 && flipped < 150; ++k) {
    const EdgeHandle e(static_cast<int>(rng() % n_edges));
    // (only flips that fold nothing: the start must pass the invariant check)
    if (am.mesh().is_flip_ok(e) && am.flip_keeps_surface(e) && am.flip_edge(e)) ++flipped;
  }
  ASSERT_TRUE(mesh_is_valid(am, 2, true));
  const int scrambled = valence_deviation(am.mesh());
  const std::vector<Vec3> before = positions(am.mesh());
  const auto old_faces = triangles(am.mesh());
  const float detail = 0.3f;
  FaceSet d = all_faces(am);
  FlipOptions o;
  o.rounds = 4;
  const FlipStats s = flip_edges(am, d, detail, o);
  EXPECT_GT(s.edges_flipped, 0u);
  EXPECT_LT(valence_deviation(am.mesh()), scrambled);
  EXPECT_TRUE(mesh_is_valid(am, 2, true));
  EXPECT_EQ(positions(am.mesh()), before);
  const TriMesh& m = am.mesh();
  for (auto f : m.faces()) {
    std::array<int, 3> t{};
    Vec3 p[3];
    int k = 0;
    for (auto v : m.fv_range(f)) {
      p[k] = m.point(v);
      t[static_cast<std::size_t>(k++)] = v.idx();
    }
    std::sort(t.begin(), t.end());
    if (old_faces.count(t)) continue;  // only the faces a flip made
    EXPECT_LE(incircle_radius(p[0], p[1], p[2]), incircle_threshold(detail)) << "face " << f.idx();
  }
}

}  // namespace
}  // namespace sculpt::engine
