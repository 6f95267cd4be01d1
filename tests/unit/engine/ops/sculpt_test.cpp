// The sculpt operator (ops/sculpt.h): each brush's displacement on tiny meshes whose exact
// answer is known, the ball boundary, inversion, and bit-identical replay.

#include "engine/ops/sculpt.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <map>
#include <utility>
#include <vector>

#include "engine/mesh/adaptive_mesh.h"
#include "engine/mesh/geometry.h"
#include "engine/mesh/invariants.h"
#include "engine/ops/domain.h"

namespace sculpt::engine {
namespace {

constexpr float kCell = 0.125f;  // grid spacing: exact in binary, so distances are exact
constexpr int kCells = 16;       // grid spans [-1, 1]^2
constexpr float kRadius = 0.5f;  // 4 cells: the vertex at (0.25, 0) is at exactly 0.5 r

using HeightFn = std::function<float(float, float)>;

// An open (kCells x kCells)-cell grid over [-1, 1]^2, z = height(x, y), every cell split
// along the same diagonal. Open boundary and anisotropic diagonals: the area normal is only
// exactly +z when the grid is flat.
TriMesh make_grid(const HeightFn& height = [](float, float) { return 0.0f; }) {
  TriMesh mesh;
  std::vector<VertexHandle> vs;
  for (int j = 0; j <= kCells; ++j)
    for (int i = 0; i <= kCells; ++i) {
      const float x = static_cast<float>(i - kCells / 2) * kCell;
      const float y = static_cast<float>(j - kCells / 2) * kCell;
      vs.push_back(mesh.add_vertex(Vec3(x, y, height(x, y))));
    }
  auto at = [&](int i, int j) { return vs[static_cast<std::size_t>(j * (kCells + 1) + i)]; };
  for (int j = 0; j < kCells; ++j)
    for (int i = 0; i < kCells; ++i) {
      mesh.add_face(at(i, j), at(i + 1, j), at(i + 1, j + 1));
      mesh.add_face(at(i, j), at(i + 1, j + 1), at(i, j + 1));
    }
  return mesh;
}

// A unit icosphere (icosahedron, midpoint-subdivided `levels` times, projected): closed,
// with valence-5 and valence-6 vertices, so vertex normals are close to but not exactly
// radial.
TriMesh make_icosphere(int levels) {
  const float t = (1.0f + std::sqrt(5.0f)) / 2.0f;
  std::vector<Vec3> pts = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0},
                           {0, -1, t}, {0, 1, t}, {0, -1, -t}, {0, 1, -t},
                           {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  for (Vec3& p : pts) p.normalize();
  std::vector<std::array<int, 3>> tris = {
      {0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
      {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
      {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<int, int>, int> mid;
    auto midpoint = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      pts.push_back(((pts[static_cast<std::size_t>(a)] + pts[static_cast<std::size_t>(b)]) * 0.5f)
                        .normalize());
      const int id = static_cast<int>(pts.size()) - 1;
      mid.emplace(key, id);
      return id;
    };
    std::vector<std::array<int, 3>> next;
    for (const auto& tri : tris) {
      const int ab = midpoint(tri[0], tri[1]), bc = midpoint(tri[1], tri[2]),
                ca = midpoint(tri[2], tri[0]);
      next.push_back({tri[0], ab, ca});
      next.push_back({tri[1], bc, ab});
      next.push_back({tri[2], ca, bc});
      next.push_back({ab, bc, ca});
    }
    tris = std::move(next);
  }
  TriMesh mesh;
  std::vector<VertexHandle> vs;
  for (const Vec3& p : pts) vs.push_back(mesh.add_vertex(p));
  for (const auto& tri : tris)
    mesh.add_face(vs[static_cast<std::size_t>(tri[0])], vs[static_cast<std::size_t>(tri[1])],
                  vs[static_cast<std::size_t>(tri[2])]);
  return mesh;
}

// The sculpt domain by brute force: every live face whose triangle meets the ball.
FaceSet domain_around(AdaptiveMesh& mesh, const Vec3& center, float radius) {
  FaceSet domain;
  domain.reset(mesh);
  const TriMesh& m = mesh.mesh();
  for (const FaceHandle f : m.faces()) {
    auto fv = m.cfv_iter(f);
    const Vec3 a = m.point(*fv++), b = m.point(*fv++), c = m.point(*fv);
    if (triangle_intersects_sphere(a, b, c, center, radius)) domain.insert(mesh, f);
  }
  return domain;
}

std::vector<Vec3> positions(const AdaptiveMesh& mesh) {
  std::vector<Vec3> out;
  for (const VertexHandle v : mesh.mesh().vertices()) out.push_back(mesh.mesh().point(v));
  return out;
}

bool bit_identical(const Vec3& a, const Vec3& b) { return std::memcmp(&a, &b, sizeof(Vec3)) == 0; }

VertexHandle nearest_vertex(const AdaptiveMesh& mesh, const Vec3& p) {
  VertexHandle best;
  float best_d = std::numeric_limits<float>::max();
  for (const VertexHandle v : mesh.mesh().vertices()) {
    const float d = (mesh.mesh().point(v) - p).sqrnorm();
    if (d < best_d) best_d = d, best = v;
  }
  return best;
}

SculptInput input_at(const Vec3& center, float strength = 0.5f, bool invert = false) {
  SculptInput in;
  in.center = center;
  in.normal = Vec3(0, 0, 1);
  in.radius_world = kRadius;
  in.strength = strength;
  in.invert = invert;
  return in;
}

// One dab of `tool` with the domain selected around `domain_center`.
SculptStats dab(AdaptiveMesh& mesh, BrushTool tool, const SculptInput& in,
                const Vec3& domain_center, GrabRegion& grab) {
  const FaceSet domain = domain_around(mesh, domain_center, in.radius_world);
  return sculpt(mesh, domain, tool, in, grab);
}
SculptStats dab(AdaptiveMesh& mesh, BrushTool tool, const SculptInput& in) {
  GrabRegion grab;
  return dab(mesh, tool, in, in.center, grab);
}

float depth() { return kDrawDepth * kRadius; }

TEST(SculptOp, DrawMovesCentreByDepthAndFollowsFalloff) {
  // flat grid: every vertex normal is exactly +z, so the area normal is exactly +z
  AdaptiveMesh mesh(make_grid());
  const std::vector<Vec3> before = positions(mesh);
  const Vec3 c(0, 0, 0);
  const VertexHandle centre = nearest_vertex(mesh, c);
  const VertexHandle half = nearest_vertex(mesh, Vec3(0.25f, 0, 0));
  const SculptStats stats = dab(mesh, BrushTool::kDraw, input_at(c, 0.5f));

  const Vec3 pc = mesh.mesh().point(centre), ph = mesh.mesh().point(half);
  EXPECT_NEAR(pc[2], depth() * 0.5f, 1e-6f);
  EXPECT_EQ(pc[0], 0.0f);
  EXPECT_EQ(pc[1], 0.0f);
  EXPECT_NEAR(ph[2], depth() * 0.5f * brush_falloff(0.5f), 1e-6f);
  EXPECT_EQ(ph[0], 0.25f);

  // outside the ball: bit-identical; inside: moved (falloff > 0 strictly inside)
  std::size_t inside = 0;
  for (const VertexHandle v : mesh.mesh().vertices()) {
    const Vec3& old = before[static_cast<std::size_t>(v.idx())];
    if ((old - c).norm() >= kRadius) {
      EXPECT_TRUE(bit_identical(mesh.mesh().point(v), old)) << "vertex " << v.idx();
    } else {
      ++inside;
      EXPECT_GT(mesh.mesh().point(v)[2], 0.0f) << "vertex " << v.idx();
    }
  }
  EXPECT_EQ(stats.vertices_moved, inside);
  EXPECT_GT(inside, 10u);
}

TEST(SculptOp, DrawInvertMovesTheOtherWay) {
  AdaptiveMesh mesh(make_grid());
  const VertexHandle centre = nearest_vertex(mesh, Vec3(0, 0, 0));
  dab(mesh, BrushTool::kDraw, input_at(Vec3(0, 0, 0), 0.5f, /*invert=*/true));
  EXPECT_NEAR(mesh.mesh().point(centre)[2], -depth() * 0.5f, 1e-6f);
}

TEST(SculptOp, DrawOffCentreBallLeavesOutsideUntouched) {
  // the ball centre lies between vertices and straddles the grid border: only vertices
  // strictly inside move, the border is not special
  AdaptiveMesh mesh(make_grid());
  const std::vector<Vec3> before = positions(mesh);
  const Vec3 c(0.93f, -0.41f, 0.0f);
  dab(mesh, BrushTool::kDraw, input_at(c, 1.0f));
  for (const VertexHandle v : mesh.mesh().vertices()) {
    const Vec3& old = before[static_cast<std::size_t>(v.idx())];
    // note: strictly inside but within ~1e-4 r of the rim, the float falloff is 0
    const float dist = (old - c).norm();
    const bool inside = dist < kRadius && brush_falloff(dist / kRadius) > 0.0f;
    EXPECT_EQ(!bit_identical(mesh.mesh().point(v), old), inside) << "vertex " << v.idx();
  }
}

TEST(SculptOp, ZeroStrengthMovesNothing) {
  AdaptiveMesh mesh(make_grid());
  const std::uint64_t before = mesh.fingerprint();
  for (int t = 0; t < kBrushToolCount; ++t) {
    if (static_cast<BrushTool>(t) == BrushTool::kGrab) continue;  // captures, never moves
    SculptInput in = input_at(Vec3(0, 0, 0), 0.0f);
    in.previous_center = Vec3(0.1f, 0, 0);
    in.has_previous = true;
    EXPECT_EQ(dab(mesh, static_cast<BrushTool>(t), in).vertices_moved, 0u) << "tool " << t;
  }
  EXPECT_EQ(mesh.fingerprint(), before);
}

TEST(SculptOp, InflateMovesSphereVerticesRadiallyAlongOwnNormals) {
  // icosphere: the brush covers a curved cap, so the area normal differs from each
  // vertex normal; inflate must use the vertex's own normal
  AdaptiveMesh mesh(make_icosphere(3));
  const std::vector<Vec3> before = positions(mesh);
  std::vector<Vec3> normals;
  for (const VertexHandle v : mesh.mesh().vertices()) normals.push_back(mesh.mesh().normal(v));
  const Vec3 c = before[0];
  const SculptStats stats = dab(mesh, BrushTool::kInflate, input_at(c, 0.8f));
  EXPECT_GT(stats.vertices_moved, 10u);
  for (const VertexHandle v : mesh.mesh().vertices()) {
    const std::size_t i = static_cast<std::size_t>(v.idx());
    const Vec3 d = mesh.mesh().point(v) - before[i];
    const float dist = (before[i] - c).norm();
    if (dist >= kRadius) {
      EXPECT_TRUE(bit_identical(mesh.mesh().point(v), before[i]));
      continue;
    }
    const float w = brush_falloff(dist / kRadius) * 0.8f;
    const Vec3 expected = normals[i] * (depth() * w);
    EXPECT_NEAR((d - expected).norm(), 0.0f, 1e-6f) << "vertex " << i;
    EXPECT_GT(mesh.mesh().point(v).norm(), before[i].norm()) << "vertex " << i;
    EXPECT_GT(OpenMesh::dot(d.normalized(), before[i].normalized()), 0.995f) << "vertex " << i;
  }
}

TEST(SculptOp, InflateInvertDeflates) {
  AdaptiveMesh mesh(make_icosphere(2));
  const Vec3 c = mesh.mesh().point(VertexHandle(0));
  dab(mesh, BrushTool::kInflate, input_at(c, 0.8f, /*invert=*/true));
  EXPECT_LT(mesh.mesh().point(VertexHandle(0)).norm(), 1.0f - 0.5f * depth() * 0.8f);
}

// z-variance of the vertices that started inside the ball around `c`
float height_variance(const AdaptiveMesh& mesh, const std::vector<Vec3>& start, const Vec3& c) {
  double sum = 0, sum2 = 0;
  int n = 0;
  for (const VertexHandle v : mesh.mesh().vertices()) {
    if ((start[static_cast<std::size_t>(v.idx())] - c).norm() >= kRadius) continue;
    const double z = mesh.mesh().point(v)[2];
    sum += z, sum2 += z * z, ++n;
  }
  return static_cast<float>(sum2 / n - (sum / n) * (sum / n));
}

HeightFn bump(float height, float width) {
  return [=](float x, float y) {
    const float r2 = (x * x + y * y) / (width * width);
    return r2 < 1.0f ? height * (1.0f - r2) * (1.0f - r2) : 0.0f;
  };
}

TEST(SculptOp, FlattenReducesHeightVarianceOfBump) {
  AdaptiveMesh mesh(make_grid(bump(0.15f, 0.4f)));
  const std::vector<Vec3> start = positions(mesh);
  const Vec3 c(0, 0, 0.05f);
  const float v0 = height_variance(mesh, start, c);
  dab(mesh, BrushTool::kFlatten, input_at(c, 1.0f));
  const float v1 = height_variance(mesh, start, c);
  EXPECT_LT(v1, 0.5f * v0);
}

TEST(SculptOp, FlattenInvertIncreasesHeightVariance) {
  AdaptiveMesh mesh(make_grid(bump(0.15f, 0.4f)));
  const std::vector<Vec3> start = positions(mesh);
  const Vec3 c(0, 0, 0.05f);
  const float v0 = height_variance(mesh, start, c);
  dab(mesh, BrushTool::kFlatten, input_at(c, 1.0f, /*invert=*/true));
  EXPECT_GT(height_variance(mesh, start, c), v0);
}

float distance_to_ring_centroid(const AdaptiveMesh& mesh, VertexHandle v) {
  Vec3 sum(0.0f);
  int n = 0;
  for (const VertexHandle u : mesh.mesh().vv_range(v)) sum += mesh.mesh().point(u), ++n;
  return (mesh.mesh().point(v) - sum / static_cast<float>(n)).norm();
}

TEST(SculptOp, SmoothPullsSpikeTowardRingCentroid) {
  // one vertex raised far above a flat grid: the worst case for a Laplacian
  auto spike = [](float x, float y) { return (x == 0.0f && y == 0.0f) ? 0.3f : 0.0f; };
  AdaptiveMesh mesh(make_grid(spike));
  const VertexHandle top = nearest_vertex(mesh, Vec3(0, 0, 0.3f));
  const float d0 = distance_to_ring_centroid(mesh, top);
  dab(mesh, BrushTool::kSmooth, input_at(Vec3(0, 0, 0.3f), 0.5f));  // w = 0.5 at the spike
  const float d1 = distance_to_ring_centroid(mesh, top);
  EXPECT_LT(d1, 0.6f * d0);
  // Jacobi: the spike moved by exactly w * (centroid of its old ring - old position)
  EXPECT_NEAR(mesh.mesh().point(top)[2], 0.3f - 0.5f * 0.3f, 1e-6f);
}

TEST(SculptOp, SmoothInvertedEnhancesDetailAlongTheNormal) {
  auto spike = [](float x, float y) { return (x == 0.0f && y == 0.0f) ? 0.3f : 0.0f; };
  AdaptiveMesh mesh(make_grid(spike));
  const VertexHandle top = nearest_vertex(mesh, Vec3(0, 0, 0.3f));
  const Vec3 n = mesh.mesh().normal(top);
  ASSERT_GT(n[2], 0.9f);
  const float d0 = distance_to_ring_centroid(mesh, top);
  Vec3 q(0.0f);
  int ring = 0;
  for (const VertexHandle u : mesh.mesh().vv_range(top)) q += mesh.mesh().point(u), ++ring;
  q /= static_cast<float>(ring);
  const Vec3 p = mesh.mesh().point(top);
  dab(mesh, BrushTool::kSmooth, input_at(Vec3(0, 0, 0.3f), 0.5f, /*invert=*/true));  // w = 0.5
  // the spike moved away from its ring's centroid along its normal by a quarter of the
  // smoothing step: p - 0.25 * w * n * dot(q - p, n), about 0.0375 up
  const Vec3 expected = p - n * (0.125f * OpenMesh::dot(q - p, n));
  EXPECT_GT(expected[2], 0.335f);
  EXPECT_NEAR((mesh.mesh().point(top) - expected).norm(), 0.0f, 1e-5f);
  EXPECT_GT(distance_to_ring_centroid(mesh, top), d0);
}

TEST(SculptOp, SmoothKeepsStraightBoundaryOnItself) {
  // a ball over the open border x = 1 of a grid with one border vertex lifted: boundary
  // vertices average only their border neighbours, so the lifted one comes down toward
  // theirs and every border vertex keeps x = 1 exactly, instead of shrinking inward toward
  // the interior neighbours (x = 0.875) as a whole-ring average would
  auto lift = [](float x, float y) { return (x == 1.0f && y == 0.0f) ? 0.1f : 0.0f; };
  AdaptiveMesh mesh(make_grid(lift));
  const std::vector<Vec3> before = positions(mesh);
  const VertexHandle lifted = nearest_vertex(mesh, Vec3(1.0f, 0.0f, 0.1f));
  dab(mesh, BrushTool::kSmooth, input_at(Vec3(1.0f, 0.0f, 0.0f), 1.0f));
  for (const VertexHandle v : mesh.mesh().vertices())
    if (before[static_cast<std::size_t>(v.idx())][0] == 1.0f &&
        std::fabs(before[static_cast<std::size_t>(v.idx())][1]) < 0.3f) {
      EXPECT_EQ(mesh.mesh().point(v)[0], 1.0f) << "vertex " << v.idx();
    }
  // Jacobi along the border: both border neighbours are at z = 0, the centre 0.1 below it
  const float w = brush_falloff(0.1f / kRadius);
  EXPECT_NEAR(mesh.mesh().point(lifted)[2], 0.1f * (1.0f - w), 1e-6f);
  EXPECT_LT(mesh.mesh().point(lifted)[2], 0.09f);
}

TEST(SculptOp, PinchPullsTangentiallyTowardCentre) {
  AdaptiveMesh mesh(make_grid());
  const std::vector<Vec3> before = positions(mesh);
  const Vec3 c(0.0625f, 0.03f, 0.0f);  // between vertices
  const SculptStats stats = dab(mesh, BrushTool::kPinch, input_at(c, 1.0f));
  EXPECT_GT(stats.vertices_moved, 10u);
  for (const VertexHandle v : mesh.mesh().vertices()) {
    const Vec3& old = before[static_cast<std::size_t>(v.idx())];
    const Vec3& now = mesh.mesh().point(v);
    EXPECT_EQ(now[2], 0.0f);
    if ((old - c).norm() < kRadius) {
      // (LE: near the rim the pull can round away)
      EXPECT_LE((now - c).norm(), (old - c).norm()) << "vertex " << v.idx();
      const float w = brush_falloff((old - c).norm() / kRadius);
      EXPECT_NEAR((now - (old + (c - old) * (0.5f * w))).norm(), 0.0f, 1e-6f);
    }
  }
}

TEST(SculptOp, PinchInvertPushesAway) {
  AdaptiveMesh mesh(make_grid());
  const std::vector<Vec3> before = positions(mesh);
  const Vec3 c(0.0625f, 0.03f, 0.0f);
  const SculptStats stats = dab(mesh, BrushTool::kPinch, input_at(c, 1.0f, /*invert=*/true));
  EXPECT_GT(stats.vertices_moved, 10u);
  for (const VertexHandle v : mesh.mesh().vertices()) {
    const Vec3& old = before[static_cast<std::size_t>(v.idx())];
    const Vec3& now = mesh.mesh().point(v);
    EXPECT_EQ(now[2], 0.0f);
    if ((old - c).norm() < kRadius) {
      // the pull of PinchPullsTangentiallyTowardCentre, reversed: away by 0.5 w
      EXPECT_GT((now - c).norm(), (old - c).norm()) << "vertex " << v.idx();
      const float w = brush_falloff((old - c).norm() / kRadius);
      EXPECT_NEAR((now - (old - (c - old) * (0.5f * w))).norm(), 0.0f, 1e-6f);
    }
  }
}

TEST(SculptOp, CreaseCarvesAndPinches) {
  AdaptiveMesh mesh(make_grid());
  const VertexHandle vc = nearest_vertex(mesh, Vec3(0, 0, 0));
  const VertexHandle vh = nearest_vertex(mesh, Vec3(0.25f, 0, 0));
  dab(mesh, BrushTool::kCrease, input_at(Vec3(0, 0, 0), 0.5f));
  const Vec3 centre = mesh.mesh().point(vc);
  EXPECT_NEAR(centre[2], -depth() * 0.25f, 1e-6f);  // w^2 with w = 0.5
  // a vertex at half radius: carved by w^2, pulled toward the centre by 0.5 w
  const float w = 0.5f * brush_falloff(0.5f);
  const Vec3 half = mesh.mesh().point(vh);
  EXPECT_NEAR(half[2], -depth() * w * w, 1e-6f);
  EXPECT_NEAR(half[0], 0.25f - 0.5f * w * 0.25f, 1e-6f);
  EXPECT_EQ(half[1], 0.0f);
}

TEST(SculptOp, CreaseInvertRaises) {
  AdaptiveMesh mesh(make_grid());
  const VertexHandle centre = nearest_vertex(mesh, Vec3(0, 0, 0));
  dab(mesh, BrushTool::kCrease, input_at(Vec3(0, 0, 0), 0.5f, /*invert=*/true));
  EXPECT_NEAR(mesh.mesh().point(centre)[2], depth() * 0.25f, 1e-6f);
}

TEST(SculptOp, ClayRaisesLowVerticesButNeverAboveThePlane) {
  // flat grid: the plane is z = D (area centre z = 0, normal +z)
  AdaptiveMesh mesh(make_grid());
  const std::vector<Vec3> before = positions(mesh);
  const Vec3 c(0, 0, 0);
  const VertexHandle centre = nearest_vertex(mesh, c);
  dab(mesh, BrushTool::kClay, input_at(c, 1.0f));
  for (const VertexHandle v : mesh.mesh().vertices()) {
    const Vec3& old = before[static_cast<std::size_t>(v.idx())];
    const float z = mesh.mesh().point(v)[2];
    EXPECT_LE(z, depth() + 1e-7f);
    if ((old - c).norm() < kRadius) {
      EXPECT_GT(z, 0.0f) << "vertex " << v.idx();
    }
  }
  EXPECT_NEAR(mesh.mesh().point(centre)[2], depth(), 1e-6f);  // w = 1
}

TEST(SculptOp, ClayLeavesVerticesAboveThePlane) {
  // one vertex far above the plane: clay only fills, it does not cut
  auto spike = [](float x, float y) { return (x == 0.25f && y == 0.0f) ? 0.3f : 0.0f; };
  AdaptiveMesh mesh(make_grid(spike));
  const std::vector<Vec3> before = positions(mesh);
  const VertexHandle top = nearest_vertex(mesh, Vec3(0.25f, 0, 0.3f));
  const VertexHandle centre = nearest_vertex(mesh, Vec3(0, 0, 0));
  dab(mesh, BrushTool::kClay, input_at(Vec3(0, 0, 0), 1.0f));
  EXPECT_TRUE(bit_identical(mesh.mesh().point(top), before[static_cast<std::size_t>(top.idx())]));
  for (const VertexHandle v : mesh.mesh().vertices())
    EXPECT_GE(mesh.mesh().point(v)[2], before[static_cast<std::size_t>(v.idx())][2]);
  // while the vertices below the plane were filled up to it (w = 1 at the centre)
  EXPECT_GT(mesh.mesh().point(centre)[2], 0.5f * depth());
}

TEST(SculptOp, GrabCapturesOnFirstDabThenMovesByDeltaTimesWeight) {
  AdaptiveMesh mesh(make_grid());
  const std::vector<Vec3> before = positions(mesh);
  GrabRegion grab;
  const Vec3 c0(0, 0, 0);
  SculptInput first = input_at(c0, 0.8f);
  EXPECT_EQ(dab(mesh, BrushTool::kGrab, first, c0, grab).vertices_moved, 0u);
  EXPECT_EQ(positions(mesh), before);
  ASSERT_FALSE(grab.vertices.empty());
  ASSERT_EQ(grab.vertices.size(), grab.weights.size());
  for (std::size_t i = 0; i < grab.vertices.size(); ++i) {
    if (i > 0) {
      EXPECT_LT(grab.vertices[i - 1].idx(), grab.vertices[i].idx());
    }
    const float dist = (before[static_cast<std::size_t>(grab.vertices[i].idx())] - c0).norm();
    EXPECT_LT(dist, kRadius);
    EXPECT_EQ(grab.weights[i], brush_falloff(dist / kRadius) * std::min(1.0f, 2.0f * 0.8f));
  }

  // second dab, one dab spacing on: the captured region follows by delta * weight
  const Vec3 c1(0.05f, 0.02f, 0.1f);
  SculptInput second = input_at(c1, 0.8f);
  second.previous_center = c0;
  second.has_previous = true;
  const SculptStats stats = dab(mesh, BrushTool::kGrab, second, c1, grab);
  EXPECT_EQ(stats.vertices_moved, grab.vertices.size());
  std::vector<float> weight(before.size(), 0.0f);
  for (std::size_t i = 0; i < grab.vertices.size(); ++i)
    weight[static_cast<std::size_t>(grab.vertices[i].idx())] = grab.weights[i];
  for (const VertexHandle v : mesh.mesh().vertices()) {
    const std::size_t i = static_cast<std::size_t>(v.idx());
    const Vec3 expected = before[i] + (c1 - c0) * weight[i];
    EXPECT_NEAR((mesh.mesh().point(v) - expected).norm(), 0.0f, 1e-6f) << "vertex " << i;
    if (weight[i] == 0.0f) {
      EXPECT_TRUE(bit_identical(mesh.mesh().point(v), before[i]));
    }
  }
}

TEST(SculptOp, GrabFarBeyondTheBrushLeavesNoFoldedFaces) {
  // a drag longer than the radius shears the leading side past zero: the guard clips the
  // moves that would fold a face, the rest still follow the cursor
  AdaptiveMesh mesh(make_grid());
  GrabRegion grab;
  // in-plane: unguarded, the vertex at 0.5 r would land behind the centre one (flipped)
  const Vec3 c0(0, 0, 0), c1(0.8f, 0.0f, 0.0f);
  dab(mesh, BrushTool::kGrab, input_at(c0, 1.0f), c0, grab);
  SculptInput second = input_at(c1, 1.0f);
  second.previous_center = c0;
  second.has_previous = true;
  const SculptStats stats = dab(mesh, BrushTool::kGrab, second, c1, grab);
  EXPECT_GT(stats.vertices_moved, 0u);
  EXPECT_LE(stats.vertices_moved, grab.vertices.size());
  const InvariantReport report = check_invariants(mesh.mesh());
  EXPECT_TRUE(report.ok) << report.summary();
}

TEST(SculptOp, GrabRecapturesWhenStrokeRestarts) {
  // a stale region from an earlier stroke is dropped at a dab without a previous centre
  AdaptiveMesh mesh(make_grid());
  GrabRegion grab;
  grab.vertices = {VertexHandle(0)};
  grab.weights = {1.0f};
  const Vec3 c(0.5f, 0.5f, 0);
  dab(mesh, BrushTool::kGrab, input_at(c, 1.0f), c, grab);
  ASSERT_FALSE(grab.vertices.empty());
  for (const VertexHandle v : grab.vertices) EXPECT_LT((mesh.mesh().point(v) - c).norm(), kRadius);
}

TEST(SculptOp, SnakeHookDragsVerticesNearPreviousCentre) {
  AdaptiveMesh mesh(make_grid());
  const std::vector<Vec3> before = positions(mesh);
  GrabRegion unused;
  const Vec3 prev(0, 0, 0), now(0.05f, 0, 0.1f);
  const VertexHandle centre = nearest_vertex(mesh, prev);
  // first dab: nothing to drag yet
  EXPECT_EQ(dab(mesh, BrushTool::kSnakeHook, input_at(prev, 0.5f), prev, unused).vertices_moved,
            0u);
  SculptInput in = input_at(now, 0.5f);
  in.previous_center = prev;
  in.has_previous = true;
  const SculptStats stats = dab(mesh, BrushTool::kSnakeHook, in, prev, unused);
  EXPECT_GT(stats.vertices_moved, 10u);
  for (const VertexHandle v : mesh.mesh().vertices()) {
    const std::size_t i = static_cast<std::size_t>(v.idx());
    const float dist = (before[i] - prev).norm();
    // the flat grid's area normal is +z: the pull (0, 0, 0.1) moves the core whole
    // (strength 0.5: min(1, 2 * 0.5) * snake_hook_falloff), the drag (0.05, 0, 0) by w
    const bool inside = dist < kRadius;
    const Vec3 expected =
        before[i] + Vec3(0, 0, 0.1f) * (inside ? snake_hook_falloff(dist / kRadius) : 0.0f) +
        Vec3(0.05f, 0, 0) * (inside ? brush_falloff(dist / kRadius) * 0.5f : 0.0f);
    EXPECT_NEAR((mesh.mesh().point(v) - expected).norm(), 0.0f, 1e-6f) << "vertex " << i;
  }
  EXPECT_NEAR(mesh.mesh().point(centre)[2], 0.1f, 1e-6f);  // the core follows the pull
  EXPECT_NEAR(mesh.mesh().point(centre)[0],
              before[static_cast<std::size_t>(centre.idx())][0] + 0.025f,
              1e-6f);  // and drags by w = 0.5
  EXPECT_FLOAT_EQ(snake_hook_falloff(0.4f), 1.0f);
  EXPECT_FLOAT_EQ(snake_hook_falloff(0.75f), 0.5f);
  EXPECT_FLOAT_EQ(snake_hook_falloff(1.0f), 0.0f);
}

TEST(SculptOp, SameDabOnTwoCopiesIsBitIdentical) {
  // a bumpy, noisy grid (no symmetry to hide order effects), every tool
  auto noisy = [](float x, float y) {
    return 0.1f * std::sin(7.0f * x) * std::cos(5.0f * y) + 0.02f * std::sin(31.0f * x * y);
  };
  for (int t = 0; t < kBrushToolCount; ++t) {
    const BrushTool tool = static_cast<BrushTool>(t);
    AdaptiveMesh a(make_grid(noisy)), b(make_grid(noisy));
    GrabRegion ga, gb;
    const Vec3 c0(0.11f, -0.07f, 0.0f), c1(0.19f, -0.02f, 0.03f);
    SculptInput first = input_at(c0, 0.7f);
    first.normal = Vec3(0.1f, 0.2f, 1.0f);
    SculptInput second = first;
    second.center = c1;
    second.previous_center = c0;
    second.has_previous = true;
    const Vec3 domain_c = tool == BrushTool::kSnakeHook ? c0 : c1;
    dab(a, tool, first, c0, ga);
    dab(b, tool, first, c0, gb);
    const SculptStats sa = dab(a, tool, second, domain_c, ga);
    const SculptStats sb = dab(b, tool, second, domain_c, gb);
    EXPECT_GT(sa.vertices_moved, 0u) << "tool " << t;
    EXPECT_EQ(sa.vertices_moved, sb.vertices_moved) << "tool " << t;
    const std::vector<Vec3> pa = positions(a), pb = positions(b);
    ASSERT_EQ(pa.size(), pb.size());
    EXPECT_EQ(std::memcmp(pa.data(), pb.data(), pa.size() * sizeof(Vec3)), 0) << "tool " << t;
    EXPECT_EQ(a.fingerprint(), b.fingerprint()) << "tool " << t;
    const InvariantReport report = check_invariants(a.mesh());
    EXPECT_TRUE(report.ok) << "tool " << t << ": " << report.summary();
  }
}

TEST(SculptOp, DomainOrderDoesNotChangeTheResult) {
  // the same faces listed in reverse order: affected vertices are sorted by handle and
  // displacements are computed from old positions, so the result is bit-identical
  auto noisy = [](float x, float y) { return 0.05f * std::sin(9.0f * x + 4.0f * y); };
  for (const BrushTool tool : {BrushTool::kSmooth, BrushTool::kFlatten, BrushTool::kDraw}) {
    AdaptiveMesh a(make_grid(noisy)), b(make_grid(noisy));
    const SculptInput in = input_at(Vec3(0.1f, 0.1f, 0.0f), 0.9f);
    GrabRegion g;
    const FaceSet da = domain_around(a, in.center, kRadius);
    FaceSet db = domain_around(b, in.center, kRadius);
    std::reverse(db.faces.begin(), db.faces.end());
    sculpt(a, da, tool, in, g);
    sculpt(b, db, tool, in, g);
    EXPECT_EQ(a.fingerprint(), b.fingerprint());
  }
}

TEST(SculptOp, PipelineDomainGivesTheSameResult) {
  // select_sculpt_domain (chunk-accelerated, what the pipeline passes) against the
  // brute-force domain of these tests, on a ball that straddles a big-face-free border
  auto noisy = [](float x, float y) { return 0.05f * std::sin(9.0f * x + 4.0f * y); };
  AdaptiveMesh a(make_grid(noisy)), b(make_grid(noisy));
  const SculptInput in = input_at(Vec3(-0.8f, 0.3f, 0.0f), 0.9f);
  GrabRegion g;
  FaceSet da;
  select_sculpt_domain(a, in.center, in.radius_world, da);
  const FaceSet db = domain_around(b, in.center, in.radius_world);
  const SculptStats sa = sculpt(a, da, BrushTool::kFlatten, in, g);
  const SculptStats sb = sculpt(b, db, BrushTool::kFlatten, in, g);
  EXPECT_GT(sa.vertices_moved, 0u);
  EXPECT_EQ(sa.vertices_moved, sb.vertices_moved);
  EXPECT_EQ(a.fingerprint(), b.fingerprint());
}

}  // namespace
}  // namespace sculpt::engine
