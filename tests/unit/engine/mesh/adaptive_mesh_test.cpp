// The gateway of AdaptiveMesh: every mutation keeps the mesh valid, chunk membership and
// bounds current, dirtiness exact, and is undone bit-identically by its edit record.

#include "engine/mesh/adaptive_mesh.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>

#include "engine/mesh/edit_record.h"
#include "engine/mesh/primitives.h"
#include "support/sculpt_support.h"

namespace sculpt::engine {
namespace {

using test::mesh_is_valid;

// Connectivity only: random raw gateway operations (flips and collapses without the
// operators' geometric checks) may fold faces, which is not what these tests are about.
::testing::AssertionResult topology_is_valid(const AdaptiveMesh& am) {
  InvariantOptions o;
  o.expected_euler = 2;
  o.expect_closed = true;
  o.fold_dot = -2.0f;
  o.min_area = 0.0f;
  const InvariantReport r = check_invariants(am.mesh(), o);
  if (r.ok) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << r.summary();
}

// Every live face is listed by exactly the chunk its property names, and lies in its bounds.
void expect_chunks_consistent(const AdaptiveMesh& am) {
  const TriMesh& m = am.mesh();
  std::vector<int> listed(m.n_faces(), 0);
  std::size_t live_total = 0;
  for (ChunkId id = 0; id < static_cast<ChunkId>(am.chunks().id_count()); ++id) {
    if (!am.chunks().is_alive(id)) continue;
    const Chunk& c = am.chunks().at(id);
    std::size_t live = 0;
    for (FaceHandle f : c.faces) {
      if (m.status(f).deleted()) continue;
      ++live;
      ++listed[static_cast<std::size_t>(f.idx())];
      ASSERT_EQ(am.chunk_of(f), id) << "face " << f.idx();
      for (auto v : m.fv_range(f)) {
        Aabb p;
        p.expand(m.point(v));
        ASSERT_TRUE(c.bounds.contains(p)) << "face " << f.idx() << " outside chunk " << id;
      }
    }
    ASSERT_EQ(live, c.live_faces) << "chunk " << id;
    live_total += live;
  }
  for (auto f : m.faces()) ASSERT_EQ(listed[static_cast<std::size_t>(f.idx())], 1) << f.idx();
  ASSERT_EQ(live_total, am.n_live_faces());
}

TEST(AdaptiveMesh, IcospherePartitionCoversEveryFaceOnce) {
  AdaptiveMesh am(make_icosphere(5));  // 20480 faces
  EXPECT_EQ(am.n_live_faces(), 20480u);
  EXPECT_GE(am.chunks().alive_count(), 20u);  // leaves of at most max_faces_per_chunk / 2
  expect_chunks_consistent(am);
  // normals of a sphere point outward
  for (auto v : am.mesh().vertices()) {
    const Vec3 p = am.mesh().point(v);
    ASSERT_GT(OpenMesh::dot(am.mesh().normal(v), p / p.norm()), 0.999f);
  }
}

TEST(AdaptiveMesh, SplitEdgeAddsOneVertexTwoFaces) {
  AdaptiveMesh am(make_icosphere(2));
  const std::size_t v0 = am.n_live_vertices(), f0 = am.n_live_faces();
  const EdgeHandle e(7);
  const auto h = am.mesh().halfedge_handle(e, 0);
  const Vec3 mid = (am.mesh().point(am.mesh().from_vertex_handle(h)) +
                    am.mesh().point(am.mesh().to_vertex_handle(h))) *
                   0.5f;
  const SplitResult r = am.split_edge(e, mid);
  EXPECT_EQ(am.n_live_vertices(), v0 + 1);
  EXPECT_EQ(am.n_live_faces(), f0 + 2);
  EXPECT_EQ(am.mesh().valence(r.vertex), 4u);
  for (int k = 0; k < 2; ++k) {
    ASSERT_TRUE(r.new_faces[k].is_valid());
    EXPECT_EQ(am.chunk_of(r.new_faces[k]), am.chunk_of(r.parent_faces[k]));
    // a connection edge joins the new vertex to an opposite corner
    const auto ch = am.mesh().halfedge_handle(r.connection_edges[k], 0);
    EXPECT_TRUE(am.mesh().from_vertex_handle(ch) == r.vertex ||
                am.mesh().to_vertex_handle(ch) == r.vertex);
  }
  EXPECT_TRUE(mesh_is_valid(am, 2, true));
  expect_chunks_consistent(am);
}

TEST(AdaptiveMesh, CollapseRefusesBoundaryAndKeepsEuler) {
  // an open plane: collapsing an edge touching the border is refused (the border is kept)
  AdaptiveMesh plane(make_plane(4, 4, 1.0f, 1.0f));
  for (auto e : plane.mesh().edges()) {
    const auto h = plane.mesh().halfedge_handle(e, 0);
    if (plane.mesh().is_boundary(plane.mesh().from_vertex_handle(h)) ||
        plane.mesh().is_boundary(plane.mesh().to_vertex_handle(h))) {
      EXPECT_FALSE(plane.collapse_edge(h, plane.mesh().point(plane.mesh().to_vertex_handle(h))));
    }
  }
  AdaptiveMesh am(make_icosphere(2));
  const auto h = am.mesh().halfedge_handle(EdgeHandle(11), 0);
  const Vec3 p = am.mesh().point(am.mesh().to_vertex_handle(h));
  ASSERT_TRUE(am.collapse_edge(h, p));
  EXPECT_EQ(am.n_live_faces(), 318u);
  EXPECT_TRUE(mesh_is_valid(am, 2, true));
  expect_chunks_consistent(am);
}

TEST(AdaptiveMesh, CollapseRefusesLinkConditionViolation) {
  // icosphere(0): every pair of adjacent vertices shares exactly its two opposite corners,
  // but collapsing until a vertex would reach valence 3 must stop before the mesh becomes a
  // doubled triangle.
  AdaptiveMesh am(make_icosphere(0));
  int collapsed = 0;
  for (int round = 0; round < 20; ++round) {
    for (auto e : am.mesh().edges()) {
      const auto h = am.mesh().halfedge_handle(e, 0);
      if (am.collapse_edge(h, am.mesh().point(am.mesh().to_vertex_handle(h)))) ++collapsed;
    }
  }
  EXPECT_GT(collapsed, 0);
  EXPECT_GE(am.n_live_vertices(), 4u);
  EXPECT_TRUE(mesh_is_valid(am, 2, true));
}

TEST(AdaptiveMesh, FlipKeepsCountsAndValidity) {
  AdaptiveMesh am(make_icosphere(2));
  int flipped = 0;
  for (int i = 0; i < 200; i += 7) flipped += am.flip_edge(EdgeHandle(i)) ? 1 : 0;
  EXPECT_GT(flipped, 10);
  EXPECT_EQ(am.n_live_faces(), 320u);
  EXPECT_TRUE(mesh_is_valid(am, 2, true));
  expect_chunks_consistent(am);
}

TEST(AdaptiveMesh, SphereQueryMatchesBruteForce) {
  AdaptiveMesh am(make_icosphere(4));
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-1.2f, 1.2f), r(0.01f, 0.6f);
  for (int q = 0; q < 50; ++q) {
    const Vec3 c(u(rng), u(rng), u(rng));
    const float radius = r(rng);
    std::vector<FaceHandle> got;
    am.faces_in_sphere(c, radius, got);
    std::vector<FaceHandle> want;
    for (auto f : am.mesh().faces()) {
      Vec3 p[3];
      int i = 0;
      for (auto v : am.mesh().fv_range(f)) p[i++] = am.mesh().point(v);
      if (triangle_intersects_sphere(p[0], p[1], p[2], c, radius)) want.push_back(f);
    }
    ASSERT_EQ(got, want) << "query " << q;
  }
}

TEST(AdaptiveMesh, BigFaceFoundEvenWithAllVerticesOutsideTheBall) {
  // a cube face is 2x2; a ball of radius 0.1 at its centre contains none of its vertices
  AdaptiveMesh am(make_cube(1.0f));
  std::vector<FaceHandle> got;
  am.faces_in_sphere(Vec3(0, 0, 1), 0.1f, got);
  EXPECT_EQ(got.size(), 2u);  // the two triangles of the +z face meet at its diagonal
}

TEST(AdaptiveMesh, PickFindsTheNearestHit) {
  AdaptiveMesh am(make_icosphere(4));
  const auto hit = am.pick(Vec3(0, 0, 3), Vec3(0, 0, -1));
  ASSERT_TRUE(hit.has_value());
  EXPECT_NEAR(hit->point[2], 1.0f, 0.01f);  // front face, not the back one at z = -1
  EXPECT_GT(hit->normal[2], 0.9f);
  EXPECT_FALSE(am.pick(Vec3(0, 0, 3), Vec3(0, 0, 1)).has_value());
  EXPECT_FALSE(am.pick(Vec3(5, 5, 3), Vec3(0, 0, -1)).has_value());
}

TEST(AdaptiveMesh, PickEqualsTheBruteForceNearestHitOnRandomRays) {
  // the chunk tree is walked nearest box first and pruned by the closest hit: the result
  // must be the one a scan of every face gives, tie-break by face index included
  AdaptiveMesh am(make_icosphere(5));
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  int hits = 0;
  for (int q = 0; q < 200; ++q) {
    const Vec3 origin = Vec3(u(rng), u(rng), u(rng)).normalized() * 3.0f;
    const Vec3 target = Vec3(u(rng), u(rng), u(rng)) * 0.9f;
    const Vec3 dir = (target - origin).normalized();
    std::optional<std::pair<float, FaceHandle>> want;
    for (auto f : am.mesh().faces()) {
      Vec3 p[3];
      int i = 0;
      for (auto v : am.mesh().fv_range(f)) p[i++] = am.mesh().point(v);
      const float t = ray_triangle(origin, dir, p[0], p[1], p[2]);
      if (t >= 0.0f && (!want || t < want->first || (t == want->first && f < want->second)))
        want = std::make_pair(t, f);
    }
    const auto got = am.pick(origin, dir);
    ASSERT_EQ(got.has_value(), want.has_value()) << "ray " << q;
    if (!got) continue;
    ++hits;
    EXPECT_EQ(got->face, want->second) << "ray " << q;
    EXPECT_EQ(got->t, want->first) << "ray " << q;
  }
  EXPECT_GT(hits, 150);  // the targets are inside the sphere: nearly every ray hits
}

TEST(AdaptiveMesh, MoveMarksExactlyTheIncidentChunksDirty) {
  AdaptiveMesh am(make_icosphere(5));
  am.drain_dirty();
  const VertexHandle v(100);
  am.move_vertex(v, am.mesh().point(v) * 1.01f);
  am.refresh_normals();
  const ChunkChanges c = am.drain_dirty();
  EXPECT_TRUE(c.removed.empty());
  ASSERT_FALSE(c.updated.empty());
  // every chunk holding a face of v or of a neighbour (normals changed) is listed
  for (auto f : am.mesh().vf_range(v))
    EXPECT_TRUE(std::binary_search(c.updated.begin(), c.updated.end(), am.chunk_of(f)));
  EXPECT_LE(c.updated.size(), 4u);
  EXPECT_TRUE(am.drain_dirty().updated.empty());
  expect_chunks_consistent(am);
}

// Random gateway operations inside an edit, then undo and redo: the fingerprint returns to
// the exact value before and after. The seed is printed on failure.
TEST(AdaptiveMesh, UndoAndRedoOfRandomEditsAreBitIdentical) {
  for (unsigned seed = 1; seed <= 6; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    AdaptiveMesh am(make_icosphere(3), ChunkOptions{256, 32});
    std::mt19937 rng(seed);
    std::vector<std::uint64_t> states{am.fingerprint()};
    std::vector<std::unique_ptr<EditRecord>> records;
    for (int edit = 0; edit < 4; ++edit) {
      am.begin_edit();
      for (int op = 0; op < 300; ++op) {
        const auto& m = am.mesh();
        const int kind = static_cast<int>(rng() % 4);
        const EdgeHandle e(static_cast<int>(rng() % m.n_edges()));
        if (m.status(e).deleted()) continue;
        const auto h = m.halfedge_handle(e, 0);
        const Vec3 a = m.point(m.from_vertex_handle(h)), b = m.point(m.to_vertex_handle(h));
        if (kind == 0) am.split_edge(e, (a + b) * 0.5f);
        if (kind == 1) am.collapse_edge(h, (a + b) * 0.5f);
        if (kind == 2) am.flip_edge(e);
        if (kind == 3) am.move_vertex(m.to_vertex_handle(h), b * 1.02f);
      }
      am.refresh_normals();
      am.rebalance_chunks();
      records.push_back(am.end_edit());
      states.push_back(am.fingerprint());
      ASSERT_TRUE(topology_is_valid(am));
      expect_chunks_consistent(am);
    }
    EXPECT_GT(am.chunks().id_count(), 6u);  // chunks split and merged along the way
    for (int i = 3; i >= 0; --i) {
      am.undo_edit(*records[static_cast<std::size_t>(i)]);
      ASSERT_EQ(am.fingerprint(), states[static_cast<std::size_t>(i)]) << "undo " << i;
      expect_chunks_consistent(am);
    }
    for (int i = 0; i < 4; ++i) {
      am.redo_edit(*records[static_cast<std::size_t>(i)]);
      ASSERT_EQ(am.fingerprint(), states[static_cast<std::size_t>(i) + 1]) << "redo " << i;
      expect_chunks_consistent(am);
    }
    ASSERT_TRUE(topology_is_valid(am));
  }
}

TEST(AdaptiveMesh, CompactKeepsTheLiveMesh) {
  AdaptiveMesh am(make_icosphere(3));
  for (int i = 0; i < 300; i += 3) {
    const auto h = am.mesh().halfedge_handle(EdgeHandle(i), 0);
    am.collapse_edge(h, am.mesh().point(am.mesh().to_vertex_handle(h)));
  }
  const std::size_t live = am.n_live_faces();
  ASSERT_GT(am.n_deleted_faces(), 0u);
  am.compact();
  EXPECT_EQ(am.n_deleted_faces(), 0u);
  EXPECT_EQ(am.mesh().n_faces(), live);
  EXPECT_TRUE(topology_is_valid(am));
  expect_chunks_consistent(am);
}

}  // namespace
}  // namespace sculpt::engine

namespace sculpt::engine {
namespace {

// Every live face appears in exactly one chunk's geometry, with its corners' positions.
TEST(AdaptiveMesh, ChunkGeometryListsEveryFaceOnce) {
  AdaptiveMesh am(make_icosphere(5));
  std::size_t faces = 0;
  ChunkGeometry g;
  for (ChunkId id = 0; id < static_cast<ChunkId>(am.chunks().id_count()); ++id) {
    if (!am.chunks().is_alive(id)) continue;
    am.chunk_geometry(id, g);
    ASSERT_EQ(g.id, id);
    ASSERT_EQ(g.indices.size() % 3, 0u);
    ASSERT_EQ(g.positions.size(), 3 * g.vertex_ids.size());
    ASSERT_EQ(g.normals.size(), g.positions.size());
    faces += g.indices.size() / 3;
    for (std::size_t i = 0; i < g.vertex_ids.size(); ++i) {
      const Vec3 p = am.mesh().point(VertexHandle(static_cast<int>(g.vertex_ids[i])));
      ASSERT_EQ(Vec3(g.positions[3 * i], g.positions[3 * i + 1], g.positions[3 * i + 2]), p);
    }
    for (std::uint32_t index : g.indices) ASSERT_LT(index, g.vertex_ids.size());
  }
  EXPECT_EQ(faces, am.n_live_faces());
}

}  // namespace
}  // namespace sculpt::engine
